/* x' = u; in event mode, count the changes of u and note when the last one was seen. */
#include "model.h"

int model_initialize(Model *m)
{
    m->u_seen = m->u;
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    (void)m;
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    m->der_x = m->u;
    return MODEL_OK;
}

int model_event(Model *m)
{
    if (m->u != m->u_seen) {
        m->changes += 1;
        m->t_change = m->time;
        m->u_seen = m->u;
    }
    return MODEL_OK;
}
