/* Counts the ticks of `tick`, ticks `third` at every third, and re-arms the countdown clock `alarm`. */
#include "model.h"

int model_initialize(Model *m)
{
    if (!(m->alarm_delay > 0.0))
        return model_fail(m, "alarm_delay = %g must be > 0", m->alarm_delay);
    m->alarm_interval = m->alarm_delay;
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
    if (m->tick) {
        m->ticks += 1;
        m->last_tick = m->time;
        if (m->ticks % 3 == 0)
            m->third = true;
    }
    if (m->alarm) {
        m->alarms += 1;
        m->alarm_interval = m->alarm_delay;
    }
    return MODEL_OK;
}
