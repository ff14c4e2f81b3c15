/* x' = -k x with k = k1 before t_switch and k2 from it on, switched by a time event; from t_step on one step
 * event (completedIntegratorStep asks for event mode), which sets `stepped`. */
#include "model.h"

int model_initialize(Model *m)
{
    m->k = m->k1;
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    m->step_event = m->t_step >= 0.0 && m->time >= m->t_step && !m->stepped;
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
    if (m->step_event)
        m->stepped = true;
    m->next_event_time = m->time < m->t_switch ? m->t_switch : 0.0;
    return MODEL_OK;
}
