/* Samples its input at every internal step of fixed size internal_step (see model.toml). */
#include <math.h>

#include "model.h"

int model_initialize(Model *m)
{
    if (!(m->internal_step > 0.0))
        return model_fail(m, "internal_step = %g must be > 0", m->internal_step);
    m->y = m->u;
    m->t_sample = m->time;
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    (void)m;
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    (void)m;
    return MODEL_OK;
}

int model_step_end(Model *m)
{
    double reached = m->internal_step * floor(m->time / m->internal_step + 1e-9);
    if (reached > m->t_sample + 0.5 * m->internal_step) {   /* at least one internal step completed */
        m->t_sample = reached;
        m->y = m->u;
    }
    return MODEL_OK;
}
