"""Sliding function eqs. (8)-(10) for the crane: q_a = x (actuated), q_u = phi (unactuated).

The desired trajectory is q^d = [x_d(t), 0], so e_a = x - x_d and e_u = phi.
"""

from __future__ import annotations

from controller.params import SurfaceParams


def sliding_terms(p: SurfaceParams, x_m: float, phi_rad: float, x_dot: float, phi_dot: float,
                  x_d: float, x_d_dot: float, x_d_ddot: float) -> tuple[float, float]:
    """Returns (sigma, qr_ddot).

    sigma = a_a x' + a_u phi' - qr'                                   eq. (9)
    qr'   = a_a x_d' - l_a (x - x_d) - l_u phi                         eq. (9)
    qr''  = a_a x_d'' - l_a (x' - x_d') - l_u phi'                     (derivative of qr')
    """
    qr_dot = p.alpha_a * x_d_dot - p.lambda_a_per_s * (x_m - x_d) - p.lambda_u_per_s * phi_rad
    sigma = p.alpha_a * x_dot + p.alpha_u * phi_dot - qr_dot
    qr_ddot = (p.alpha_a * x_d_ddot - p.lambda_a_per_s * (x_dot - x_d_dot)
               - p.lambda_u_per_s * phi_dot)
    return sigma, qr_ddot
