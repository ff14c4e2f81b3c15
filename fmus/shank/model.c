/*
 * Ankle joint and cylinder geometry of the exoskeleton (docs/model.md, paper Eqs 10-11 and A1-A4).
 *
 * phi is measured from the downward vertical, so gravity restores (a pendulum). Frame: x horizontal,
 * y vertical up, origin on the joint axis. d1 = (x1, x2) is fixed to the frame, d2 = (x3, x4) is fixed to
 * the link and turns with it by phi (counter-clockwise). With l1 = |d1|, l2 = |d2| (Eq A2) and the included
 * angle psi = phi + atan2(x4, x3) - atan2(x2, x1):
 *
 *   l(phi)   = sqrt(l1^2 + l2^2 - 2 l1 l2 cos psi)                          Eq A3
 *   M(phi)   = dl/dphi = l1 l2 sin(psi) / l                                 virtual work; |M| is Eq A4
 *   dM/dphi  = (l1 l2 cos(psi) - M^2) / l
 *   x_c      = l - l_0 - x_c0,   xc_dot = M phi_dot                         Eq 11
 *   J phi''  = M F_cyl - m g r sin(phi)                                     Eq 10, corrected
 *   xc_ddot  = dM/dphi phi_dot^2 + M phi''
 *
 * F_cyl > 0 extends the cylinder; the power it delivers, F_cyl xc_dot, equals the joint power M F_cyl phi_dot.
 *
 * l1, l2 and the angles alpha1 = atan2(x2, x1), alpha2 = atan2(x4, x3) are calculated parameters, set once at
 * initialisation; an RK4 stage needs only M (model_derivatives), the outputs are computed once per step.
 */
#include <math.h>

#include "model.h"

typedef struct {
    double l, M, dM;
} Geometry;

/* l1, l2 and the angles of d1 and d2 (at phi = 0), which depend on the parameters only. */
static void constants(Model *m)
{
    m->l1 = hypot(m->x1, m->x2);
    m->l2 = hypot(m->x3, m->x4);
    m->alpha1 = atan2(m->x2, m->x1);
    m->alpha2 = atan2(m->x4, m->x3);
}

static double included_angle(const Model *m, double phi)
{
    return phi + m->alpha2 - m->alpha1;
}

static double length(const Model *m, double k, double cos_psi)
{
    return sqrt(m->l1 * m->l1 + m->l2 * m->l2 - 2.0 * k * cos_psi);
}

static Geometry geometry(const Model *m, double phi)
{
    const double psi = included_angle(m, phi);
    const double k = m->l1 * m->l2;
    Geometry g;

    g.l = length(m, k, cos(psi));
    g.M = k * sin(psi) / g.l;
    g.dM = (k * cos(psi) - g.M * g.M) / g.l;
    return g;
}

/* M alone: all an RK4 stage needs (the core calls model_derivatives without model_outputs). */
static double moment_arm(const Model *m, double phi)
{
    const double psi = included_angle(m, phi);
    const double k = m->l1 * m->l2;

    return k * sin(psi) / length(m, k, cos(psi));
}

static double joint_acceleration(const Model *m, double M)
{
    return (M * m->F_cyl - m->m * m->g * m->r * sin(m->phi)) / m->J;
}

int model_initialize(Model *m)
{
    if (!(m->J > 0.0))
        return model_fail(m, "joint inertia J = %g kg.m2 must be positive", m->J);
    constants(m);
    if (!(m->l1 > 0.0) || !(m->l2 > 0.0))
        return model_fail(m, "mounting points d1 = (x1, x2) and d2 = (x3, x4) must not lie on the joint axis");

    m->phi = m->phi0;
    m->phi_dot = m->phi_dot0;
    if (!(geometry(m, m->phi).l > 0.0))
        return model_fail(m, "the mounting points coincide at phi0 = %g rad: cylinder length is zero", m->phi0);
    return MODEL_OK;
}

int model_outputs(Model *m)
{
    const Geometry g = geometry(m, m->phi);

    m->l = g.l;
    m->M = g.M;
    m->dM_dphi = g.dM;
    m->x_c = g.l - m->l_0 - m->x_c0;
    m->xc_dot = g.M * m->phi_dot;
    m->xc_ddot = g.dM * m->phi_dot * m->phi_dot + g.M * joint_acceleration(m, g.M);
    return MODEL_OK;
}

int model_derivatives(Model *m)
{
    m->der_phi = m->phi_dot;
    m->der_phi_dot = joint_acceleration(m, moment_arm(m, m->phi));
    return MODEL_OK;
}
