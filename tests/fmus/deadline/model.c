/* x' = 1; ends the simulation once its time reaches t_stop (see model.toml). */
#include "model.h"

int model_initialize(Model *m)
{
    m->x = 0.0;
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    if (m->time >= m->t_stop - 1e-9 * (1.0 + m->t_stop))
        m->terminate = true;   /* sticky: once asked, the request stays */
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    m->der_x = 1.0;
    return MODEL_OK;
}
