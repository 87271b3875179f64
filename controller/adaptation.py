"""Projection eq. (7) and the adaptive laws eq. (18), in discrete time.

The paper writes the laws in continuous time. At the control period T we integrate them
with forward Euler and project by clipping:

    theta[k+1] = clip(theta[k] + T * alpha[k], theta_min, theta_max)

This is eq. (7) in discrete form: a component at a bound whose update points outwards stays
at the bound, any other component follows alpha. Unlike a literal Euler step of eq. (7),
clipping also keeps theta inside the bounds when one step would jump past them, so theta
never leaves [theta_min, theta_max] at any step.
"""

from __future__ import annotations


def project(theta: float, alpha: float, lower: float, upper: float) -> float:
    """Continuous-time projection eq. (7): the admissible rate of one component."""
    if theta <= lower and alpha < 0.0:
        return 0.0
    if theta >= upper and alpha > 0.0:
        return 0.0
    return alpha


def projected_step(theta: list[float], rate: list[float], dt_s: float,
                   lower: float, upper: float) -> list[float]:
    """One discrete step of theta' = proj(rate), staying within [lower, upper]."""
    out = []
    for t, r in zip(theta, rate):
        v = t + dt_s * r
        out.append(lower if v < lower else upper if v > upper else v)
    return out


def adapt(theta: list[float], gain: float, xi: list[float], dt_s: float,
          lower: float, upper: float) -> list[float]:
    """Eq. (18) in discrete time for a rate of the form gain * xi, as one fused loop.

    Equal to ``projected_step(theta, [gain * x for x in xi], dt_s, lower, upper)``, with
    gain = gamma_f sigma for theta_f and gamma_g sigma w for theta_g.
    """
    out = []
    for t, x in zip(theta, xi):
        v = t + dt_s * (gain * x)
        out.append(lower if v < lower else upper if v > upper else v)
    return out
