/* Counts the ticks of the triggered input clock and samples the clocked input at each. */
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

int model_event(Model *m)
{
    if (m->trigger) {
        m->count += 1;
        m->sampled = m->value;
    }
    return MODEL_OK;
}
