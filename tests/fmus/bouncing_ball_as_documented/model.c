/* Our model of the documented BouncingBall (see model.toml): a falling ball that loses a share 1 - e of its
 * speed at each bounce and stops when the rebound is slower than v_min. */
#include "model.h"

int model_initialize(Model *m)
{
    if (!(m->g < 0.0))
        return model_fail(m, "g = %g must be negative (it acts downwards: der(v) = g)", m->g);
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    m->floor = m->resting ? 1.0 : m->h;
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    m->der_h = m->resting ? 0.0 : m->v;
    m->der_v = m->resting ? 0.0 : m->g;
    return MODEL_OK;
}

int model_event(Model *m)
{
    if (!m->resting && m->h <= 0.0 && m->v < 0.0) {
        m->h = 0.0;
        m->v = -m->e * m->v;
        if (m->v < m->v_min) {
            m->h = 0.0;
            m->v = 0.0;
            m->resting = true;
        }
    }
    return MODEL_OK;
}
