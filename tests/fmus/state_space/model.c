/* Linear state-space model: x' = A x + B u (A 3x3, B diagonal), y = x. */
#include "model.h"

int model_initialize(Model *m)
{
    m->x1 = m->x1_0;
    m->x2 = m->x2_0;
    m->x3 = m->x3_0;
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    m->y1 = m->x1;
    m->y2 = m->x2;
    m->y3 = m->x3;
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    m->der_x1 = m->a11 * m->x1 + m->a12 * m->x2 + m->a13 * m->x3 + m->b1 * m->u1;
    m->der_x2 = m->a21 * m->x1 + m->a22 * m->x2 + m->a23 * m->x3 + m->b2 * m->u2;
    m->der_x3 = m->a31 * m->x1 + m->a32 * m->x2 + m->a33 * m->x3 + m->b3 * m->u3;
    return MODEL_OK;
}

/* The directional derivatives: the linear map itself (the outputs y are fields of their own, y = x). */
int model_directional(const Model *m, Model *d)
{
    d->der_x1 = m->a11 * d->x1 + m->a12 * d->x2 + m->a13 * d->x3 + m->b1 * d->u1;
    d->der_x2 = m->a21 * d->x1 + m->a22 * d->x2 + m->a23 * d->x3 + m->b2 * d->u2;
    d->der_x3 = m->a31 * d->x1 + m->a32 * d->x2 + m->a33 * d->x3 + m->b3 * d->u3;
    d->y1 = d->x1;
    d->y2 = d->x2;
    d->y3 = d->x3;
    return MODEL_OK;
}
