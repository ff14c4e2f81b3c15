/*
 * Physical servo valve and asymmetric cylinder of the ankle actuator (docs/model.md, "Physical plant"): the two
 * chamber pressures of paper Eqs 3-6 without the reduction of Eqs 7-9, the valve as four metering edges.
 *
 * States: chamber pressures p_1, p_2 [Pa, relative to the tank], spool position x_v [A equivalent], piston
 * position x_c [m] (integrated from the xc_dot input, so the volumes follow the stroke).
 *
 *   dx_v/dt = (k_s u - x_v) / tau                                                       Eq 13
 *   Q_1 = K_v [x_v+ r(p_s - p_1) - x_v- r(p_1)] + K_c (p_s - p_1) - K_c p_1           P->A, A->T edges
 *   Q_2 = K_v [x_v+ r(p_2) - x_v- r(p_s - p_2)] + K_c p_2 - K_c (p_s - p_2)           B->T, P->B edges
 *   dp_1/dt = beta / V_1 (Q_1 - A1 xc_dot - C_in (p_1 - p_2) - C_ex p_1),  V_1 = V0 + A1 x_c     Eq 3, 5
 *   dp_2/dt = beta / V_2 (-Q_2 + A2 xc_dot + C_in (p_1 - p_2) - C_ex p_2), V_2 = V0 - A2 x_c     Eq 4, 6
 *   F_L = A1 p_1 - A2 p_2                                                              Eq 8
 *
 * x_v+ = max(x_v, 0), x_v- = max(-x_v, 0); r(dp) = sgn(dp) sqrt(|dp|) above the laminar transition p_tr and the
 * odd cubic sqrt(p_tr) (5 z - z^3) / 4, z = dp / p_tr, below it (value and slope continuous at |dp| = p_tr).
 * K_v = K_q / sqrt(p_s / 2), and every edge has the laminar null-leakage conductance K_c: at p_1 = p_2 = p_s / 2
 * the flow gain is K_q and the flow-pressure coefficient K_c, so the linearisation is the reduced model's Eq 15.
 *
 * Pressure limits: a derivative that drives a pressure below the vapour pressure p_v or above the relief
 * pressure p_relief fades to zero over the band p_band before the limit (ideal cavitation and relief). `valid` is
 * 1 while both pressures are outside the bands, i.e. while the clamps do not act and the model is the physics.
 *
 * Friction (Eq 12, Stribeck exponent made even, sgn(0) = 0) as in fmus/hydraulic_servo: F_rod = F_L - F_f.
 */
#include <math.h>

#include "model.h"

static void coefficients(Model *m)
{
    const double area = m->A1 + m->A2;
    const double k_ce2 = 2.0 * m->K_c + 2.0 * m->C_in + m->C_ex;

    m->K_v = m->K_q / sqrt(0.5 * m->p_s);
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

/* sgn(dp) sqrt(|dp|) with a laminar (odd cubic) region |dp| < p_tr. */
static double root(const Model *m, double dp)
{
    if (fabs(dp) >= m->p_tr)
        return dp > 0.0 ? sqrt(dp) : -sqrt(-dp);
    const double z = dp / m->p_tr;
    return sqrt(m->p_tr) * z * (5.0 - z * z) * 0.25;
}

/* Ideal limit: the share of a pressure derivative `rate` that acts at pressure p (1 outside the bands). */
static double limited(const Model *m, double p, double rate)
{
    const double room = rate > 0.0 ? m->p_relief - p : p - m->p_v;
    if (room >= m->p_band)
        return rate;
    if (room <= 0.0)
        return 0.0;
    const double z = room / m->p_band;
    return rate * z * z * (3.0 - 2.0 * z);
}

static void flows(Model *m)
{
    const double open = m->x_v > 0.0 ? m->x_v : 0.0, close = m->x_v < 0.0 ? -m->x_v : 0.0;
    const double ps = m->p_s, p1 = m->p_1, p2 = m->p_2;

    m->Q_1 = m->K_v * (open * root(m, ps - p1) - close * root(m, p1)) + m->K_c * (ps - 2.0 * p1);
    m->Q_2 = m->K_v * (open * root(m, p2) - close * root(m, ps - p2)) + m->K_c * (2.0 * p2 - ps);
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
    if (!(m->p_s > 0.0))
        return model_fail(m, "supply pressure p_s = %g Pa must be positive", m->p_s);
    if (!(m->p_tr > 0.0) || !(m->p_band > 0.0))
        return model_fail(m, "p_tr = %g and p_band = %g Pa must be positive", m->p_tr, m->p_band);
    if (!(m->p_relief - m->p_v > 2.0 * m->p_band))
        return model_fail(m, "p_relief = %g Pa must exceed p_v = %g Pa by more than 2 p_band = %g Pa",
                          m->p_relief, m->p_v, 2.0 * m->p_band);
    if (m->K_c < 0.0 || m->C_in < 0.0 || m->C_ex < 0.0)
        return model_fail(m, "K_c, C_in, C_ex must not be negative");
    if (!(m->V0 + m->A1 * m->x_c0 > 0.0) || !(m->V0 - m->A2 * m->x_c0 > 0.0))
        return model_fail(m, "x_c0 = %g m leaves a chamber with no volume (V0 = %g m3)", m->x_c0, m->V0);

    /* the reduced model's initial state: F_L0 with p_1 + p_2 = p_s (Eq 9) */
    const double p_L = (2.0 * m->F_L0 + (m->A2 - m->A1) * m->p_s) / (m->A1 + m->A2);
    m->p_1 = 0.5 * (m->p_s + p_L);
    m->p_2 = 0.5 * (m->p_s - p_L);
    m->x_v = m->x_v0;
    m->x_c = m->x_c0;
    coefficients(m);
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    const double lo = m->p_v + m->p_band, hi = m->p_relief - m->p_band;

    if (!(m->V0 + m->A1 * m->x_c > 0.0) || !(m->V0 - m->A2 * m->x_c > 0.0))
        return model_fail(m, "piston at x_c = %g m leaves a chamber with no volume (V0 = %g m3)", m->x_c, m->V0);

    flows(m);
    m->F_L = m->A1 * m->p_1 - m->A2 * m->p_2;
    m->p_L = m->p_1 - m->p_2;
    m->q_L = 0.5 * (m->Q_1 + m->Q_2);
    m->F_f = friction(m, m->xc_dot);
    m->F_rod = m->F_L - m->F_f;
    m->valid = (m->p_1 > lo && m->p_1 < hi && m->p_2 > lo && m->p_2 < hi) ? 1.0 : 0.0;
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    const double v = m->xc_dot, cross = m->C_in * (m->p_1 - m->p_2);
    const double V1 = m->V0 + m->A1 * m->x_c, V2 = m->V0 - m->A2 * m->x_c;

    flows(m);
    m->der_p_1 = limited(m, m->p_1, m->beta / V1 * (m->Q_1 - m->A1 * v - cross - m->C_ex * m->p_1));
    m->der_p_2 = limited(m, m->p_2, m->beta / V2 * (-m->Q_2 + m->A2 * v + cross - m->C_ex * m->p_2));
    m->der_x_v = (m->k_s * m->u - m->x_v) / m->tau;
    m->der_x_c = v;
    return MODEL_OK;
}
