/* Bouncing ball for co-simulation with events: h' = v, v' = -g; at h = 0 falling, v -> -e v (h = 0); a rebound
 * slower than v_min rests. */
#include "model.h"

int model_initialize(Model *m)
{
    if (!(m->e >= 0.0 && m->e < 1.0))
        return model_fail(m, "coefficient of restitution e = %g must be in [0, 1)", m->e);
    if (!(m->g > 0.0))
        return model_fail(m, "gravity g = %g must be > 0", m->g);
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
    m->der_v = m->resting ? 0.0 : -m->g;
    return MODEL_OK;
}

int model_event(Model *m)
{
    if (!m->resting && m->h <= 0.0 && m->v < 0.0) {
        m->h = 0.0;
        m->v = -m->e * m->v;
        m->bounces += 1;
        m->last_bounce = m->time;
        if (m->v < m->v_min) {
            m->v = 0.0;
            m->resting = true;
        }
    }
    return MODEL_OK;
}
