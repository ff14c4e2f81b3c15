/* Two outputs from one input: y = u, z = k u (see model.toml). */
#include "model.h"

int model_initialize(Model *m)
{
    (void)m;
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    m->y = m->u;
    m->z = m->k * m->u;
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    (void)m;
    return MODEL_OK;
}
