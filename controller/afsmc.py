"""The adaptive fuzzy sliding-mode controller, eqs. (18), (19), (22).

    w = (-theta_f^T xi_f + qr'') / (theta_g^T xi_g)                              eq. (19)
    u = w - (mu / g_) sigma - K sign(sigma)                                      eq. (22)
    theta_f' = proj(gamma_f sigma xi_f),  theta_g' = proj(gamma_g sigma xi_g w)  eq. (18)

Eq. (26) of the paper divides by theta_f^T xi_f: a printing error (docs/paper.md, printed error 1); we
implement eq. (22). Both fuzzy systems use the same 12 rules on (sigma, sigma_dot), so
xi_f = xi_g = xi. theta_g stays within [theta_g_min, theta_g_max] with theta_g_min > 0 and xi
sums to 1, so the denominator of eq. (19) is at least theta_g_min: w is always finite.
"""

from __future__ import annotations

from controller.adaptation import adapt
from controller.fuzzy import N_RULES, FuzzyRegressor, defuzzify
from controller.law import SlidingModeLaw
from controller.params import ControllerParams
from controller.switching import switching_term


class Afsmc(SlidingModeLaw):
    """AFSMC for the gantry crane; ``step`` is called once per control period."""

    # the centroids of the two fuzzy systems, rule by rule
    adaptive_names = (tuple(f"theta_f_{i}" for i in range(N_RULES))
                      + tuple(f"theta_g_{i}" for i in range(N_RULES)))

    def __init__(self, params: ControllerParams = ControllerParams()):
        super().__init__(params)
        self.regressor = FuzzyRegressor(params.fuzzy)
        self._sigma_gain = params.mu_per_s / params.g_lower
        self.reset()

    def reset(self) -> None:
        super().reset()
        a = self.params.adaptation
        self.theta_f = [a.theta_f0] * N_RULES
        self.theta_g = [a.theta_g0] * N_RULES
        self.xi = [1.0 / N_RULES] * N_RULES

    def adaptive_values(self) -> tuple[float, ...]:
        return (*self.theta_f, *self.theta_g)

    def step(self, x_m: float, phi_rad: float, x_d: float, x_d_dot: float,
             x_d_ddot: float) -> float:
        p, a = self.params, self.params.adaptation
        s = self._estimate(x_m, phi_rad, x_d, x_d_dot, x_d_ddot)
        xi = self.regressor(s.sigma, s.sigma_dot)
        w = (-defuzzify(self.theta_f, xi) + s.qr_ddot) / defuzzify(self.theta_g, xi)  # eq. (19)
        s.w_n = w
        s.switching_n = switching_term(p.switching, p.switching_gain_n, s.sigma)
        s.force_n = w - self._sigma_gain * s.sigma - s.switching_n  # eq. (22)
        # eq. (18): theta_f' = proj(gamma_f sigma xi), theta_g' = proj(gamma_g sigma xi w)
        self.theta_f = adapt(self.theta_f, a.gamma_f * s.sigma, xi, p.period_s,
                             a.theta_f_min, a.theta_f_max)
        self.theta_g = adapt(self.theta_g, a.gamma_g * s.sigma * w, xi, p.period_s,
                             a.theta_g_min, a.theta_g_max)
        self.xi = xi
        return s.force_n
