/* Ends the simulation once its time reaches t_stop (see model.toml). */
#include "model.h"

int model_initialize(Model *m)
{
    m->y = m->time;
    m->steps = 0;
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
    m->y = m->time;
    m->steps += 1;
    if (m->time >= m->t_stop - 1e-9 * (1.0 + m->t_stop))
        m->terminate = true;
    return MODEL_OK;
}
