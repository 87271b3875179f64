"""Independent reference model of the gantry-crane plant, eq. (25), for testing the FMU.

Written apart from ``fmu/src/model.c`` and on purpose along a different route: the
equations of motion are derived here from the Lagrangian ingredients, the mass matrix
``M(q)`` of eq. (25) with its derivative, and the potential energy ``V(q)``:

    M(q) q_dd + c(q, q_d) + dV/dq + friction(q_d) + eta = [u, 0]

with the Coriolis/centripetal vector from the Christoffel symbols of ``M(q)``,
``c_i = sum_jk Gamma_ijk q_d_j q_d_k``, ``Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2``.
For this mass matrix that gives ``c = [-m l sin(phi) phi_d^2, 0]``, the Euler-Lagrange term
(docs/paper.md, printed error 2). ``coriolis_form=1`` replaces the first entry by the term printed in
eq. (25), ``-m l sin(phi) x_d phi_d``. The acceleration is then a generic 2x2 linear solve.

Coulomb friction ``P sign(v)`` is smoothed to ``P tanh(v / v_eps)`` exactly as in the FMU:
this is a modelling decision, not an approximation the oracle should check.

The integration is scipy's ``solve_ivp`` (DOP853, tight tolerances), restarted at every
change of the inputs, which are held constant between communication points (zero-order
hold, as the FMU sees them).

Plain Python floats on purpose: it is a few microseconds per right-hand side, which keeps
10 s runs with thousands of input changes fast enough for the test suite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

X, PHI, X_DOT, PHI_DOT = range(4)


@dataclass(frozen=True)
class PlantParams:
    """Plant data, SI units (paper Section V; v_eps is the tanh scale of sign(.))."""

    M_kg: float = 2.70
    l_m: float = 0.795
    g0_m_s2: float = 9.8065
    B_x_N_s_m: float = 0.17
    B_phi_N_m_s_rad: float = 0.04
    P_x_N: float = 0.90
    P_phi_N_m: float = 0.45
    v_eps: float = 1e-3  # [m/s] on x_dot, [rad/s] on phi_dot
    coriolis_form: int = 0  # 0: Euler-Lagrange, 1: as printed in eq. (25)


def mass_matrix(phi_rad: float, m_kg: float, p: PlantParams) -> tuple[tuple[float, float], tuple[float, float]]:
    """M(q) of eq. (25) [kg, kg m; kg m, kg m^2]."""
    a = p.M_kg + m_kg
    b = m_kg * p.l_m * math.cos(phi_rad)
    return ((a, b), (b, m_kg * p.l_m**2))


def mass_matrix_dphi(phi_rad: float, m_kg: float, p: PlantParams) -> tuple[tuple[float, float], tuple[float, float]]:
    """dM/dphi; M does not depend on x, so dM/dx = 0."""
    b = -m_kg * p.l_m * math.sin(phi_rad)
    return ((0.0, b), (b, 0.0))


def coriolis_vector(phi_rad: float, q_dot: tuple[float, float], m_kg: float, p: PlantParams) -> list[float]:
    """c(q, q_d) from the Christoffel symbols of M(q) (first kind)."""
    dM = (((0.0, 0.0), (0.0, 0.0)), mass_matrix_dphi(phi_rad, m_kg, p))  # dM[k][i][j] = dM_ij/dq_k
    c = [0.0, 0.0]
    for i in range(2):
        for j in range(2):
            for k in range(2):
                gamma = 0.5 * (dM[k][i][j] + dM[j][i][k] - dM[i][j][k])
                c[i] += gamma * q_dot[j] * q_dot[k]
    if p.coriolis_form == 1:
        c[0] = -m_kg * p.l_m * math.sin(phi_rad) * q_dot[0] * q_dot[1]  # as printed in eq. (25)
    return c


def potential_gradient(phi_rad: float, m_kg: float, p: PlantParams) -> tuple[float, float]:
    """dV/dq with V = -m g0 l cos(phi) (payload height below the trolley)."""
    return (0.0, m_kg * p.g0_m_s2 * p.l_m * math.sin(phi_rad))


def friction(q_dot: tuple[float, float], p: PlantParams) -> tuple[float, float]:
    """Viscous plus tanh-smoothed Coulomb friction of eq. (25) [N, N m]."""
    return (
        p.B_x_N_s_m * q_dot[0] + p.P_x_N * math.tanh(q_dot[0] / p.v_eps),
        p.B_phi_N_m_s_rad * q_dot[1] + p.P_phi_N_m * math.tanh(q_dot[1] / p.v_eps),
    )


def rhs(t: float, y, u: tuple[float, float, float, float], p: PlantParams) -> list[float]:
    """dy/dt for y = [x, phi, x_dot, phi_dot], u = (force [N], eta_x [N], eta_phi [N m], m [kg])."""
    del t  # autonomous; inputs are held by the caller
    force, eta_x, eta_phi, m = u
    phi = float(y[PHI])
    q_dot = (float(y[X_DOT]), float(y[PHI_DOT]))
    (a11, a12), (a21, a22) = mass_matrix(phi, m, p)
    c = coriolis_vector(phi, q_dot, m, p)
    g = potential_gradient(phi, m, p)
    f = friction(q_dot, p)
    b1 = force - c[0] - g[0] - f[0] - eta_x
    b2 = 0.0 - c[1] - g[1] - f[1] - eta_phi
    det = a11 * a22 - a12 * a21
    return [q_dot[0], q_dot[1], (b1 * a22 - a12 * b2) / det, (a11 * b2 - a21 * b1) / det]


def simulate_zoh(
    t_s: np.ndarray,
    inputs: np.ndarray,
    y0: tuple[float, float, float, float],
    p: PlantParams = PlantParams(),
    method: str = "DOP853",
    rtol: float = 1e-11,
    atol: float = 1e-12,
) -> np.ndarray:
    """Integrate with zero-order-hold inputs.

    Args:
        t_s: communication points, shape (N+1,), increasing [s].
        inputs: shape (N, 4), row k = (force [N], eta_x [N], eta_phi [N m], payload_mass [kg])
            held on [t_k, t_k+1).
        y0: state at t_s[0], (x [m], phi [rad], x_dot [m/s], phi_dot [rad/s]).

    Returns:
        states at t_s, shape (N+1, 4).

    Consecutive intervals with identical inputs are integrated in one go (the right-hand
    side is the same there); the integration restarts at every change of the inputs.
    """
    t_s = np.asarray(t_s, dtype=float)
    inputs = np.asarray(inputs, dtype=float)
    n = len(t_s) - 1
    if inputs.shape != (n, 4):
        raise ValueError(f"inputs must have shape ({n}, 4), got {inputs.shape}")
    changes = np.flatnonzero(np.any(inputs[1:] != inputs[:-1], axis=1)) + 1
    bounds = [0, *changes.tolist(), n]

    y = np.empty((n + 1, 4))
    y[0] = y0
    for k, j in zip(bounds[:-1], bounds[1:]):
        u = tuple(float(v) for v in inputs[k])
        sol = solve_ivp(
            rhs, (t_s[k], t_s[j]), y[k], method=method, t_eval=t_s[k + 1 : j + 1],
            args=(u, p), rtol=rtol, atol=atol,
        )
        if not sol.success:
            raise RuntimeError(f"oracle integration failed on [{t_s[k]}, {t_s[j]}] s: {sol.message}")
        y[k + 1 : j + 1] = sol.y.T
    return y
