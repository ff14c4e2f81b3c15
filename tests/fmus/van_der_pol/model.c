/* Van der Pol oscillator: x0' = x1, x1' = mu (1 - x0^2) x1 - x0. */
#include "model.h"

int model_initialize(Model *m)
{
    (void)m;
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    (void)m;
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    m->der_x0 = m->x1;
    m->der_x1 = m->mu * (1.0 - m->x0 * m->x0) * m->x1 - m->x0;
    return MODEL_OK;
}

/* The Jacobian's columns for fmi2GetDirectionalDerivative / fmi3GetDirectionalDerivative. */
int model_directional(const Model *m, Model *d)
{
    d->der_x0 = d->x1;
    d->der_x1 = m->mu * (1.0 - m->x0 * m->x0) * d->x1 - (2.0 * m->mu * m->x0 * m->x1 + 1.0) * d->x0;
    return MODEL_OK;
}
