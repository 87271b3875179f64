"""The adaptive fuzzy sliding-mode controller, eqs. (18), (19), (22).

    w = (-theta_f^T xi_f + qr'') / (theta_g^T xi_g)                              eq. (19)
    u = w - (mu / g_) sigma - K sign(sigma)                                      eq. (22)
    theta_f' = proj(gamma_f sigma xi_f),  theta_g' = proj(gamma_g sigma xi_g w)  eq. (18)

Eq. (26) of the paper divides by theta_f^T xi_f: a printing error (docs/paper.md, printed error 1); we
implement eq. (22). Both fuzzy systems use the same 12 rules on (sigma, sigma_dot), so
xi_f = xi_g = xi. theta_g stays within [theta_g_min, theta_g_max] with theta_g_min > 0 and xi
sums to 1, so the denominator of eq. (19) is at least theta_g_min: w is always finite.

Two implementations of one step:

- ``step_reference`` writes the equations as they read, with ``FuzzyRegressor``,
  ``defuzzify`` and ``adapt``, over all 12 rules.
- ``step``, the one the loops call, uses that with triangular sets at most 2 x 2 = 4 rules
  fire: both sets on sigma, and the 2 neighbouring triangles on sigma_dot around it. A rule
  that does not fire adds 0 to every sum of eqs. (6) and (19) and keeps its centroids in
  eq. (18), so ``step`` computes the regressor, both defuzzifications and the adaptation over
  those 4 rules only, with the same floating-point operations in the same order. The results
  are equal bit for bit (tests/test_laws.py checks this on random inputs and parameters),
  given theta starts within its bounds, as ``AdaptationParams.check`` requires. (One
  exception: the sign of a centroid that is zero can differ when a bound or theta0 is -0.0.
  No output sees that sign, because every sum starts at 0.0.) With gaussian sets every rule
  fires, and ``step`` is ``step_reference``.

``theta_f`` and ``theta_g`` are lists that ``step`` updates in place; ``xi`` is built from the
4 rules when it is read.
"""

from __future__ import annotations

from dataclasses import dataclass

from controller.adaptation import adapt
from controller.fuzzy import N_RULES, N_SIGMA_DOT_SETS, FuzzyRegressor, defuzzify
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
        a, f, sw = params.adaptation, self.regressor, params.switching
        self._fused = _FusedConstants(
            f.sigma_range, f.centres[0], f.spacing, params.switching_gain_n,
            None if sw.kind == "sign" else sw.boundary_layer, self._sigma_gain, params.period_s,
            a.gamma_f, a.gamma_g, a.theta_f_min, a.theta_f_max, a.theta_g_min, a.theta_g_max,
            a.enabled)
        if params.fuzzy.shape != "triangular":  # every rule fires: nothing to fuse
            self.step = self.step_reference
        self.reset()

    def reset(self) -> None:
        super().reset()
        a = self.params.adaptation
        self.theta_f = [a.theta_f0] * N_RULES
        self.theta_g = [a.theta_g0] * N_RULES
        self._xi: list[float] | None = [1.0 / N_RULES] * N_RULES
        self._fired = (0, 0.0, 0.0, 0.0, 0.0)

    @property
    def xi(self) -> list[float]:
        """The regressor xi of the last step, eq. (6): 12 numbers that sum to 1."""
        if self._xi is None:  # the fused step keeps the 4 rules that can fire, in _fired
            j, x0, x1, x2, x3 = self._fired
            xi = [0.0] * N_RULES
            xi[j], xi[j + 1], xi[j + N_SIGMA_DOT_SETS], xi[j + N_SIGMA_DOT_SETS + 1] = \
                x0, x1, x2, x3
            self._xi = xi
        return self._xi

    def adaptive_values(self) -> tuple[float, ...]:
        return (*self.theta_f, *self.theta_g)

    def step_reference(self, x_m: float, phi_rad: float, x_d: float, x_d_dot: float,
                       x_d_ddot: float) -> float:
        """One step, the equations as they read (any fuzzy sets)."""
        p, a = self.params, self.params.adaptation
        s = self._estimate_reference(x_m, phi_rad, x_d, x_d_dot, x_d_ddot)
        xi = self.regressor(s.sigma, s.sigma_dot)
        w = (-defuzzify(self.theta_f, xi) + s.qr_ddot) / defuzzify(self.theta_g, xi)  # eq. (19)
        s.w_n = w
        s.switching_n = switching_term(p.switching, p.switching_gain_n, s.sigma)
        s.force_n = w - self._sigma_gain * s.sigma - s.switching_n  # eq. (22)
        self._xi = xi
        if not a.enabled:  # the ablation: theta stays at theta0
            return s.force_n
        # eq. (18): theta_f' = proj(gamma_f sigma xi), theta_g' = proj(gamma_g sigma xi w)
        self.theta_f = adapt(self.theta_f, a.gamma_f * s.sigma, xi, p.period_s,
                             a.theta_f_min, a.theta_f_max)
        self.theta_g = adapt(self.theta_g, a.gamma_g * s.sigma * w, xi, p.period_s,
                             a.theta_g_min, a.theta_g_max)
        return s.force_n

    def step(self, x_m: float, phi_rad: float, x_d: float, x_d_dot: float,
             x_d_ddot: float) -> float:
        """One step over the 4 rules that can fire (triangular sets); equals ``step_reference``."""
        s = self._estimate(x_m, phi_rad, x_d, x_d_dot, x_d_ddot)
        sigma = s.sigma
        c = self._fused
        # eq. (5): the degrees of N and P on sigma, as FuzzyRegressor.sigma_memberships
        mu_p = 0.5 * (sigma / c.sigma_range + 1.0)
        mu_p = 0.0 if mu_p < 0.0 else 1.0 if mu_p > 1.0 else mu_p
        mu_n = 1.0 - mu_p
        # eq. (5): triangles j, j + 1 on sigma_dot (the others 0), as FuzzyRegressor._triangles
        u = (s.sigma_dot - c.c0) / c.spacing
        if u <= 0.0:
            j, mu_j, mu_j1 = 0, 1.0, 0.0
        elif u >= _LAST_SET:
            j, mu_j, mu_j1 = _LAST_SET - 1, 0.0, 1.0
        else:
            j = int(u)
            mu_j1 = u - j
            mu_j = 1.0 - mu_j1
        # eqs. (5)-(6): the product t-norm, normalised, of rules k0, k1 (sigma N), k2, k3 (sigma
        # P); other xi are 0. Degrees >= 0: their sum in rule order is FuzzyRegressor's from 0.0.
        k0, k1, k2, k3 = j, j + 1, j + N_SIGMA_DOT_SETS, j + N_SIGMA_DOT_SETS + 1
        f0, f1, f2, f3 = mu_n * mu_j, mu_n * mu_j1, mu_p * mu_j, mu_p * mu_j1
        total = f0 + f1 + f2 + f3
        x0, x1, x2, x3 = f0 / total, f1 / total, f2 / total, f3 / total
        tf, tg = self.theta_f, self.theta_g
        # eq. (19), each theta^T xi summed from 0.0 in rule order, as defuzzify
        w = ((-(0.0 + tf[k0] * x0 + tf[k1] * x1 + tf[k2] * x2 + tf[k3] * x3) + s.qr_ddot)
             / (0.0 + tg[k0] * x0 + tg[k1] * x1 + tg[k2] * x2 + tg[k3] * x3))
        if c.boundary_layer is None:  # K sign(sigma), as switching_term
            sw = c.K * (1.0 if sigma > 0.0 else -1.0 if sigma < 0.0 else 0.0)
        else:  # K sat(sigma / Phi)
            r = sigma / c.boundary_layer
            sw = c.K * (1.0 if r > 1.0 else -1.0 if r < -1.0 else r)
        s.w_n, s.switching_n = w, sw
        s.force_n = force = w - c.sigma_gain * sigma - sw  # eq. (22)
        self._xi, self._fired = None, (j, x0, x1, x2, x3)
        if not c.adapt:  # the ablation: theta stays at theta0
            return force
        # eq. (18) as adapt(): theta <- clip(theta + T (gain xi), lo, hi), projection eq. (7)
        T, lo, hi, g = c.period_s, c.theta_f_min, c.theta_f_max, c.gamma_f * sigma
        v = tf[k0] + T * (g * x0)
        tf[k0] = lo if v < lo else hi if v > hi else v
        v = tf[k1] + T * (g * x1)
        tf[k1] = lo if v < lo else hi if v > hi else v
        v = tf[k2] + T * (g * x2)
        tf[k2] = lo if v < lo else hi if v > hi else v
        v = tf[k3] + T * (g * x3)
        tf[k3] = lo if v < lo else hi if v > hi else v
        lo, hi, g = c.theta_g_min, c.theta_g_max, c.gamma_g * sigma * w
        v = tg[k0] + T * (g * x0)
        tg[k0] = lo if v < lo else hi if v > hi else v
        v = tg[k1] + T * (g * x1)
        tg[k1] = lo if v < lo else hi if v > hi else v
        v = tg[k2] + T * (g * x2)
        tg[k2] = lo if v < lo else hi if v > hi else v
        v = tg[k3] + T * (g * x3)
        tg[k3] = lo if v < lo else hi if v > hi else v
        return force


_LAST_SET = N_SIGMA_DOT_SETS - 1


@dataclass(frozen=True, slots=True)
class _FusedConstants:
    """What ``Afsmc.step`` needs of the params, gathered once (one lookup each)."""

    sigma_range: float  # fuzzy sets
    c0: float
    spacing: float
    K: float  # switching gain
    boundary_layer: float | None  # Phi for sat, None for sign
    sigma_gain: float  # mu / g_
    period_s: float
    gamma_f: float  # adaptation and projection
    gamma_g: float
    theta_f_min: float
    theta_f_max: float
    theta_g_min: float
    theta_g_max: float
    adapt: bool  # eq. (18) on (the ablation switch off: theta stays at theta0)
