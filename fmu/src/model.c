/*
 * model.c -- gantry-crane physics, eq. (25), and the fixed-step RK4 integrator.
 *
 * Physics only: nothing here knows about FMI. See model.h for the equations,
 * the units and where this departs from the paper.
 */
#include <math.h>

#include "model.h"

/* Section V of the paper: crane parameters; v_eps and h_max are our choices. */
void crane_default_params(CraneParams *p)
{
    p->M_kg = 2.70;
    p->l_m = 0.795;
    p->g0_m_s2 = 9.8065;
    p->B_x_N_s_m = 0.17;
    p->B_phi_N_m_s_rad = 0.04;
    p->P_x_N = 0.90;
    p->P_phi_N_m = 0.45;
    p->v_eps = 1e-3;   /* tanh(v / 1e-3) is within 1e-8 of sign(v) for |v| > 10 mm/s */
    p->h_max_s = 1e-4; /* 10 RK4 substeps per 1 ms bench cycle */
    p->coriolis_form = CRANE_CORIOLIS_LAGRANGE;
}

void crane_default_inputs(CraneInputs *u)
{
    u->force_N = 0.0;
    u->eta_x_N = 0.0;
    u->eta_phi_N_m = 0.0;
    u->payload_mass_kg = 2.24;
}

/* docs/paper.md: (x0, phi0) = (0 m, 0.2 rad), velocities zero. */
void crane_default_state(CraneState *s)
{
    s->v[CRANE_X] = 0.0;
    s->v[CRANE_PHI] = 0.2;
    s->v[CRANE_X_DOT] = 0.0;
    s->v[CRANE_PHI_DOT] = 0.0;
}

void crane_derivative(const CraneParams *p, const CraneInputs *u,
                      const CraneState *s, CraneState *ds)
{
    const double M = p->M_kg;
    const double m = u->payload_mass_kg;
    const double l = p->l_m;
    const double phi = s->v[CRANE_PHI];
    const double x_d = s->v[CRANE_X_DOT];
    const double phi_d = s->v[CRANE_PHI_DOT];
    const double sin_phi = sin(phi);
    const double cos_phi = cos(phi);

    /* eq. (25), first row of the velocity terms: Coriolis/centripetal term C.
       Lagrangian by default; the printed x_d phi_d form does not conserve energy
       (tests/test_fmu.py measures it), docs/paper.md, printed error 2. */
    const double C = (p->coriolis_form == CRANE_CORIOLIS_PRINTED)
                         ? -m * l * sin_phi * x_d * phi_d
                         : -m * l * sin_phi * phi_d * phi_d;

    /* eq. (25) moved to the right: r = [u, 0] - h(q, q_d) - eta, with
       P sign(v) smoothed to P tanh(v / v_eps). */
    const double r_x = u->force_N - C - p->B_x_N_s_m * x_d
                       - p->P_x_N * tanh(x_d / p->v_eps) - u->eta_x_N;
    const double r_phi = -m * p->g0_m_s2 * l * sin_phi - p->B_phi_N_m_s_rad * phi_d
                         - p->P_phi_N_m * tanh(phi_d / p->v_eps) - u->eta_phi_N_m;

    /* Mass matrix of eq. (25) inverted by Cramer's rule:
       det = (M+m) m l^2 - (m l cos phi)^2 = m l^2 (M + m sin^2 phi) > 0. */
    const double a_xphi = m * l * cos_phi;
    const double det = m * l * l * (M + m * sin_phi * sin_phi);

    ds->v[CRANE_X] = x_d;
    ds->v[CRANE_PHI] = phi_d;
    ds->v[CRANE_X_DOT] = (m * l * l * r_x - a_xphi * r_phi) / det;
    ds->v[CRANE_PHI_DOT] = ((M + m) * r_phi - a_xphi * r_x) / det;
}

void crane_rk4_step(const CraneParams *p, const CraneInputs *u,
                    CraneState *s, double h_s)
{
    CraneState k1, k2, k3, k4, tmp;
    int i;

    crane_derivative(p, u, s, &k1);
    for (i = 0; i < CRANE_NX; i++) tmp.v[i] = s->v[i] + 0.5 * h_s * k1.v[i];
    crane_derivative(p, u, &tmp, &k2);
    for (i = 0; i < CRANE_NX; i++) tmp.v[i] = s->v[i] + 0.5 * h_s * k2.v[i];
    crane_derivative(p, u, &tmp, &k3);
    for (i = 0; i < CRANE_NX; i++) tmp.v[i] = s->v[i] + h_s * k3.v[i];
    crane_derivative(p, u, &tmp, &k4);

    for (i = 0; i < CRANE_NX; i++) {
        s->v[i] += h_s / 6.0 * (k1.v[i] + 2.0 * k2.v[i] + 2.0 * k3.v[i] + k4.v[i]);
    }
}

long crane_substep_count(double h_s, double h_max_s)
{
    /* The guard absorbs rounding in h / h_max only (1e-3 / 1e-4 = 10.000000000000002);
       a step that is really longer than n h_max by more than 1e-12 gets n + 1. */
    const double n = ceil(h_s / h_max_s * (1.0 - 1e-12));

    if (!(n <= (double)CRANE_MAX_SUBSTEPS)) return CRANE_MAX_SUBSTEPS + 1; /* also NaN */
    if (n < 1.0) return 1;
    return (long)n;
}

static int state_is_finite(const CraneState *s)
{
    int i;
    for (i = 0; i < CRANE_NX; i++) {
        if (!isfinite(s->v[i])) return 0;
    }
    return 1;
}

CraneResult crane_advance(const CraneParams *p, const CraneInputs *u,
                          CraneState *s, double h_s)
{
    const long n = crane_substep_count(h_s, p->h_max_s);
    const double h_sub = h_s / (double)n;
    CraneState work = *s;
    long k;

    if (n > CRANE_MAX_SUBSTEPS) return CRANE_TOO_MANY_SUBSTEPS;

    for (k = 0; k < n; k++) crane_rk4_step(p, u, &work, h_sub);

    if (!state_is_finite(&work)) return CRANE_NONFINITE;
    *s = work;
    return CRANE_OK;
}
