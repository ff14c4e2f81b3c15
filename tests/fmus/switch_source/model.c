/* y = y0 before t_switch, y1 from it on: a time event announced through next_event_time. */
#include "model.h"

int model_initialize(Model *m)
{
    m->on = m->time >= m->t_switch;
    m->y = m->on ? m->y1 : m->y0;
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

int model_event(Model *m)
{
    m->on = m->time >= m->t_switch;
    m->y = m->on ? m->y1 : m->y0;
    m->next_event_time = m->on ? 0.0 : m->t_switch;
    return MODEL_OK;
}
