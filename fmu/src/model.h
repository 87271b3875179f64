/*
 * model.h -- physics of the gantry crane, eq. (25) of the paper, and its RK4 integrator.
 *
 * Pure C99 on plain structs: no FMI types, no I/O, no allocation. The FMI glue
 * (fmi2_cs.c) owns the values and calls these functions.
 *
 * Eq. (25), with q = [x, phi]:
 *
 *   [ M+m         m l cos(phi) ] [ x_dd   ]   [ C + B_x x_d + P_x sgn(x_d)                     ]   [ eta_x   ]   [ u ]
 *   [ m l cos(phi)  m l^2      ] [ phi_dd ] + [ m g0 l sin(phi) + B_phi phi_d + P_phi sgn(phi_d) ] + [ eta_phi ] = [ 0 ]
 *
 * Departures from the paper (docs/paper.md, printed error 2):
 *  - C = -m l sin(phi) phi_d^2 (Euler-Lagrange) by default; the printed
 *    C = -m l sin(phi) x_d phi_d is available as CRANE_CORIOLIS_PRINTED.
 *  - sgn(v) is smoothed to tanh(v / v_eps) so the right-hand side is Lipschitz
 *    and a fixed-step RK4 stays accurate through velocity reversals.
 *
 * Domain: M, m, l, v_eps, h_max > 0 (then det = m l^2 (M + m sin^2 phi) > 0).
 * The caller checks it; these functions assume it.
 */
#ifndef CRANE_MODEL_H
#define CRANE_MODEL_H

typedef enum {
    CRANE_CORIOLIS_LAGRANGE = 0, /* C = -m l sin(phi) phi_d^2 (default)          */
    CRANE_CORIOLIS_PRINTED = 1   /* C = -m l sin(phi) x_d phi_d (paper, eq. (25)) */
} CraneCoriolisForm;

/* Constant plant data. */
typedef struct {
    double M_kg;              /* trolley mass M [kg]                         */
    double l_m;               /* rope length l [m]                           */
    double g0_m_s2;           /* gravitational acceleration g0 [m/s2]        */
    double B_x_N_s_m;         /* trolley viscous friction B_x [N/(m/s)]      */
    double B_phi_N_m_s_rad;   /* sway viscous friction B_phi [N.m/(rad/s)]   */
    double P_x_N;             /* trolley Coulomb friction P_x [N]            */
    double P_phi_N_m;         /* sway Coulomb friction P_phi [N.m]           */
    double v_eps;             /* tanh scale: [m/s] on x_d, [rad/s] on phi_d   */
    double h_max_s;           /* largest RK4 substep [s]                     */
    CraneCoriolisForm coriolis_form;
} CraneParams;

/* Inputs, held constant over one call of crane_advance (zero-order hold). */
typedef struct {
    double force_N;           /* trolley driving force u [N]                 */
    double eta_x_N;           /* disturbance on the trolley row [N]          */
    double eta_phi_N_m;       /* disturbance on the sway row [N.m]           */
    double payload_mass_kg;   /* payload mass m [kg]                         */
} CraneInputs;

/* State vector indices. */
enum { CRANE_X = 0, CRANE_PHI = 1, CRANE_X_DOT = 2, CRANE_PHI_DOT = 3, CRANE_NX = 4 };

/* s.v = [x [m], phi [rad], x_dot [m/s], phi_dot [rad/s]]. */
typedef struct {
    double v[CRANE_NX];
} CraneState;

/* Result of crane_advance. */
typedef enum {
    CRANE_OK = 0,
    CRANE_NONFINITE = 1,      /* the state left the finite numbers; input state kept */
    CRANE_TOO_MANY_SUBSTEPS = 2 /* h / h_max above CRANE_MAX_SUBSTEPS; state kept  */
} CraneResult;

/* Upper bound on substeps per call, so that a huge h cannot hang the caller. */
#define CRANE_MAX_SUBSTEPS 100000000L

/* Paper values (Section V): M = 2.70 kg, l = 0.795 m, ...; v_eps = 1e-3, h_max = 1e-4 s. */
void crane_default_params(CraneParams *p);

/* Paper values: payload m = 2.24 kg, no force, no disturbance. */
void crane_default_inputs(CraneInputs *u);

/* Paper initial state (x, phi, x_dot, phi_dot) = (0 m, 0.2 rad, 0, 0). */
void crane_default_state(CraneState *s);

/* Time derivative ds = f(s, u) of eq. (25), solved for [x_dd, phi_dd]. */
void crane_derivative(const CraneParams *p, const CraneInputs *u,
                      const CraneState *s, CraneState *ds);

/* One classical Runge-Kutta (RK4) step of h_s [s], in place. */
void crane_rk4_step(const CraneParams *p, const CraneInputs *u,
                    CraneState *s, double h_s);

/* Substeps n = ceil(h / h_max) (>= 1) taken for a step of h_s [s]. A relative
   guard of 1e-12 keeps 1e-3 / 1e-4 at 10 instead of 11. Returns a value above
   CRANE_MAX_SUBSTEPS if the step is too long. Assumes h_s > 0, h_max_s > 0. */
long crane_substep_count(double h_s, double h_max_s);

/* Advance s by h_s [s] with n = crane_substep_count(h_s, h_max) equal RK4 substeps
   of h_s / n, inputs held. On anything but CRANE_OK, *s is unchanged. */
CraneResult crane_advance(const CraneParams *p, const CraneInputs *u,
                          CraneState *s, double h_s);

#endif /* CRANE_MODEL_H */
