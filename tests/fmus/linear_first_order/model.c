/* x' = -a x + b u, y = x, x(0) = x0 (see model.toml). */
#include "model.h"

int model_initialize(Model *m)
{
    m->y = m->x0;
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    (void)m;
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    m->der_y = -m->a * m->y + m->b * m->u;
    return MODEL_OK;
}
