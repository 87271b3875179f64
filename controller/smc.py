"""Classical sliding-mode control eq. (12) with the nominal crane model: the baseline.

For the crane of eq. (25) without friction and disturbance (the paper counts those in eta),
solving the 2x2 inertia matrix gives, with s = sin phi, c = cos phi, m the nominal payload,
det = m l^2 (M + m s^2), r1 = m l s phi'^2 and r2 = -m g0 l s:

    x''   = h_a + D_a u,   h_a = (m l^2 r1 - m l c r2) / det,    D_a = m l^2 / det
    phi'' = h_u + D_u u,   h_u = ((M + m) r2 - m l c r1) / det,  D_u = -m l c / det

    F = a_a h_a + a_u h_u,  G = a_a D_a + a_u D_u                                 eq. (11)
    u = G^-1 (-F - mu sigma + qr'') - K sign(sigma)                              eq. (12)

G > 0 as long as a_a > a_u cos(phi) / l, which holds for the paper's gains.
"""

from __future__ import annotations

import math

from controller.law import SlidingModeLaw
from controller.switching import switching_term


def nominal_terms(M: float, m: float, l: float, g0: float, phi: float,
                  phi_dot: float) -> tuple[float, float, float, float]:
    """(h_a, h_u, D_a, D_u) of eqs. (3)-(4) for the frictionless crane."""
    s, c = math.sin(phi), math.cos(phi)
    det = m * l * l * (M + m * s * s)
    # -h of eq. (1): the Coriolis/centrifugal and gravity terms moved to the right-hand side
    r1 = m * l * s * phi_dot * phi_dot
    r2 = -m * g0 * l * s
    h_a = (m * l * l * r1 - m * l * c * r2) / det
    h_u = ((M + m) * r2 - m * l * c * r1) / det
    D_a = m * l * l / det
    D_u = -m * l * c / det
    return h_a, h_u, D_a, D_u


class Smc(SlidingModeLaw):
    """SMC eq. (12) using the nominal model of ``params.nominal``; mu and K are the SMC's own
    (``smc_mu_per_s``, ``smc_switching_gain_n``) where given, else the shared ones."""

    def __init__(self, params):
        super().__init__(params)
        self._mu = params.mu_per_s if params.smc_mu_per_s is None else params.smc_mu_per_s
        self._K = (params.switching_gain_n if params.smc_switching_gain_n is None
                   else params.smc_switching_gain_n)

    def step(self, x_m: float, phi_rad: float, x_d: float, x_d_dot: float,
             x_d_ddot: float) -> float:
        p, n, sp = self.params, self.params.nominal, self.params.surface
        s = self._estimate(x_m, phi_rad, x_d, x_d_dot, x_d_ddot)
        h_a, h_u, D_a, D_u = nominal_terms(n.M_kg, n.m_kg, n.l_m, n.g0_m_per_s2,
                                           phi_rad, s.phi_dot)
        F = sp.alpha_a * h_a + sp.alpha_u * h_u  # eq. (11)
        G = sp.alpha_a * D_a + sp.alpha_u * D_u
        s.switching_n = switching_term(p.switching, self._K, s.sigma)
        s.force_n = (-F - self._mu * s.sigma + s.qr_ddot) / G - s.switching_n  # eq. (12)
        return s.force_n
