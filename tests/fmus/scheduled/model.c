/* Three model partitions (periodic, countdown, triggered): each counts and notes its place in `seq`. */
#include "model.h"

int model_initialize(Model *m)
{
    (void)m;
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

static void ran(Model *m, int partition)
{
    m->seq = (m->seq % 10) * 10 + partition;
    m->t_last = m->time;
}

int model_event(Model *m)
{
    if (m->periodic) {
        m->n_periodic += 1;
        ran(m, 1);
        if (m->n_periodic % 2 == 1)
            m->countdown_interval = 0.1;
        if (m->n_periodic % 3 == 0)
            m->out = true;
    }
    if (m->countdown) {
        m->n_countdown += 1;
        ran(m, 2);
    }
    if (m->triggered) {
        m->n_triggered += 1;
        ran(m, 3);
    }
    return MODEL_OK;
}
