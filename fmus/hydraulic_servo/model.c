/*
 * Hydraulic servo of the exoskeleton ankle actuator (docs/model.md, paper Eqs 1-9 and 12-15).
 *
 * States: load force F_L = A1 p1 - A2 p2 and spool position x_v (in A of equivalent command current).
 *
 *   dx_v/dt = (k_s u - x_v) / tau                                        Eq 13
 *   dF_L/dt = n1 x_v - n2 xc_dot - n3 F_L + n4                           Eq 15
 *
 *   n1 = beta (A1 + A2) K_q / V0            n2 = beta (A1 + A2)^2 / (2 V0)
 *   n3 = 2 beta (K_c + C_tl) / V0           n4 = -n3 (A2 - A1) p_s / 2
 *   C_tl = C_in + C_ex / 2                  total leakage derived from Eqs 2-6 and 9 (printed Eq 7/14 differ)
 *
 * Chamber pressures follow from p1 + p2 = p_s (Eq 9) and Eq 8:
 *   p_L = (2 F_L + (A2 - A1) p_s) / (A1 + A2),  p1 = (p_s + p_L) / 2,  p2 = (p_s - p_L) / 2.
 *
 * Friction (Eq 12, Stribeck exponent made even in the velocity, sgn(0) = 0):
 *   F_f = [F_c + (F_s - F_c) exp(-(v / v_s)^2)] sgn(v) + b v,   F_rod = F_L - F_f.
 */
#include <math.h>

#include "model.h"

static void coefficients(Model *m)
{
    const double area = m->A1 + m->A2;
    const double k_ce2 = 2.0 * m->K_c + 2.0 * m->C_in + m->C_ex;

    m->n1 = m->beta * area * m->K_q / m->V0;
    m->n2 = m->beta * area * area / (2.0 * m->V0);
    m->n3 = m->beta * k_ce2 / m->V0;
    m->n4 = -m->beta * k_ce2 * (m->A2 - m->A1) * m->p_s / (2.0 * m->V0);
}

static double friction(const Model *m, double v)
{
    const double ratio = v / m->v_s;
    const double sgn = (v > 0.0) - (v < 0.0);

    return (m->F_c + (m->F_s - m->F_c) * exp(-ratio * ratio)) * sgn + m->b * v;
}

int model_initialize(Model *m)
{
    if (!(m->beta > 0.0))
        return model_fail(m, "bulk modulus beta = %g Pa must be positive", m->beta);
    if (!(m->A1 > 0.0) || !(m->A2 > 0.0))
        return model_fail(m, "piston areas A1 = %g, A2 = %g m2 must be positive", m->A1, m->A2);
    if (!(m->V0 > 0.0))
        return model_fail(m, "chamber volume V0 = %g m3 must be positive", m->V0);
    if (!(m->tau > 0.0))
        return model_fail(m, "spool time constant tau = %g s must be positive", m->tau);
    if (!(m->v_s > 0.0))
        return model_fail(m, "Stribeck velocity v_s = %g m/s must be positive", m->v_s);
    if (m->K_c < 0.0 || m->C_in < 0.0 || m->C_ex < 0.0)
        return model_fail(m, "K_c, C_in, C_ex must not be negative");

    m->F_L = m->F_L0;
    m->x_v = m->x_v0;
    coefficients(m);
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    m->p_L = (2.0 * m->F_L + (m->A2 - m->A1) * m->p_s) / (m->A1 + m->A2);
    m->p_1 = 0.5 * (m->p_s + m->p_L);
    m->p_2 = 0.5 * (m->p_s - m->p_L);
    m->q_L = m->K_q * m->x_v - m->K_c * m->p_L;
    m->F_f = friction(m, m->xc_dot);
    m->F_rod = m->F_L - m->F_f;
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    m->der_F_L = m->n1 * m->x_v - m->n2 * m->xc_dot - m->n3 * m->F_L + m->n4;
    m->der_x_v = (m->k_s * m->u - m->x_v) / m->tau;
    return MODEL_OK;
}

/* The linearisation (fmi2GetDirectionalDerivative / fmi3GetDirectionalDerivative): the derivatives and pressures
 * are linear; the friction's slope is that of its smooth part, b and the Stribeck term, also at v = 0, where the
 * Coulomb and static parts jump and have none. */
int model_directional(const Model *m, Model *d)
{
    const double ratio = m->xc_dot / m->v_s;
    const double sgn = (m->xc_dot > 0.0) - (m->xc_dot < 0.0);
    const double df_dv = -2.0 * (m->F_s - m->F_c) * exp(-ratio * ratio) * ratio / m->v_s * sgn + m->b;

    d->der_F_L = m->n1 * d->x_v - m->n2 * d->xc_dot - m->n3 * d->F_L;
    d->der_x_v = (m->k_s * d->u - d->x_v) / m->tau;
    d->p_L = 2.0 * d->F_L / (m->A1 + m->A2);
    d->p_1 = 0.5 * d->p_L;
    d->p_2 = -0.5 * d->p_L;
    d->q_L = m->K_q * d->x_v - m->K_c * d->p_L;
    d->F_f = df_dv * d->xc_dot;
    d->F_rod = d->F_L - d->F_f;
    return MODEL_OK;
}
