/* x' = -k x with k = k1 before t_switch and k2 from it on, switched by a time event. */
#include "model.h"

int model_initialize(Model *m)
{
    m->k = m->k1;
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    (void)m;
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    m->der_x = -m->k * m->x;
    return MODEL_OK;
}

int model_event(Model *m)
{
    if (m->time >= m->t_switch)
        m->k = m->k2;
    m->next_event_time = m->time < m->t_switch ? m->t_switch : 0.0;
    return MODEL_OK;
}
