"""What the AFSMC's proof assumes of the plant, checked against a plant's numbers.

The sliding variable obeys sigma' = f + g u (eq. 10) with, for the crane of eq. (25) without
friction (controller/smc.py: D_a, D_u),

    g(phi) = alpha_a D_a + alpha_u D_u = (alpha_a - alpha_u cos(phi) / l) / (M + m sin^2 phi)

Eq. (22) divides mu sigma by g_, which the proof takes for a lower bound of g (Assumption 2):
g >= g_ > 0 over the operating range. With the paper's numbers g(0) = 0.137 1/kg while
g_ = 1/(M+m) = 0.202 1/kg: not a lower bound. g vanishes where l = alpha_u cos(phi) / alpha_a
(0.5 m for the paper's surface) and changes sign below: the command's gain on sigma then
points the wrong way.
"""

from __future__ import annotations

import math

from controller.params import ControllerParams

# g within this factor of zero, relative to g_, counts as "near l = alpha_u / alpha_a"
NEAR_ZERO_FRACTION = 0.25


def input_gain(params: ControllerParams, M_kg: float, m_kg: float, l_m: float,
               phi_rad: float) -> float:
    """g(phi) above, [1/kg]."""
    sp = params.surface
    s, c = math.sin(phi_rad), math.cos(phi_rad)
    return (sp.alpha_a - sp.alpha_u * c / l_m) / (M_kg + m_kg * s * s)


def lowest_input_gain(params: ControllerParams, M_kg: float, masses_kg, l_m: float,
                      phi_max_rad: float, steps: int = 64) -> float:
    """The smallest g over |phi| <= phi_max_rad and the payload masses given."""
    return min(input_gain(params, M_kg, m, l_m, phi_max_rad * i / steps)
               for m in masses_kg for i in range(-steps, steps + 1))


def assumption_warnings(params: ControllerParams, M_kg: float, masses_kg, l_m: float,
                        phi_max_rad: float) -> list[str]:
    """One line per assumption of the AFSMC the plant violates ([] for the SMC)."""
    if params.kind != "afsmc":
        return []
    g_min = lowest_input_gain(params, M_kg, masses_kg, l_m, phi_max_rad)
    g_ = params.g_lower
    out = []
    if g_min < g_:
        out.append(f"g_ = {g_:.3g} 1/kg is not a lower bound of g: g reaches {g_min:.3g} 1/kg "
                   f"for |phi| <= {phi_max_rad:.2g} rad (Assumption 2 of the AFSMC)")
    ratio = params.surface.alpha_u / params.surface.alpha_a
    if g_min <= NEAR_ZERO_FRACTION * g_:
        out.append(f"rope length {l_m:g} m is near alpha_u / alpha_a = {ratio:g} m: g falls to "
                   f"{g_min:.3g} 1/kg, the command's gain on sigma vanishes or reverses")
    return out
