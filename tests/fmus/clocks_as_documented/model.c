/* Our model of the documented Clocks test FMU (see model.toml): one partition per input clock. */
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

/* One more input clock tick: outClock ticks at every fifth. */
static void counted(Model *m)
{
    m->totalInClockTicks += 1;
    if (m->totalInClockTicks % 5 == 0)
        m->outClock = true;
}

int model_event(Model *m)
{
    if (m->inClock1) {
        m->inClock1Ticks += 1;
        counted(m);
        if (m->time > 3.5 && m->time < 4.5)     /* the tick at 4 s sets the countdown clock to tick now */
            m->inClock3_interval = 0.0;
    }
    if (m->inClock2) {
        m->inClock2Ticks += 1;
        m->result2 += m->input2;
        m->input2 = 0;
        counted(m);
    }
    if (m->inClock3) {
        m->inClock3Ticks += 1;
        m->output3 = 1000;
        counted(m);
    }
    return MODEL_OK;
}
