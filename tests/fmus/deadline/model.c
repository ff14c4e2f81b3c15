/* x' = 1; ends the simulation once its time reaches t_stop (see model.toml). */
#include "model.h"

int model_initialize(Model *m)
{
    m->x = 0.0;
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    /* from the time of this evaluation only: a model-exchange integrator evaluates the model ahead of the
     * point it reports (CVODE steps past communication points and interpolates), so a latched request would
     * end the run at a time the FMU never reached */
    m->terminate = m->time >= m->t_stop - 1e-9 * (1.0 + m->t_stop);
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    m->der_x = 1.0;
    return MODEL_OK;
}
