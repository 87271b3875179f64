"""The fuzzy system of eqs. (5)-(6): 2 sets on sigma x 6 sets on sigma_dot = 12 rules.

The paper shows the sets only in Fig. 2, which the text does not reproduce; this is our
choice (docs/paper.md, "What the paper leaves open"):

- on sigma, two sets N and P: N is 1 for sigma <= -R_s, 0 for sigma >= +R_s, linear between;
  P = 1 - N;
- on sigma_dot, six sets with centres c_0..c_5 spread evenly over [-R_d, +R_d]:
  ``triangular`` (default): triangles reaching 0 at the neighbouring centres, the outer
  two are shoulders (1 beyond their centre), so the six always sum to 1;
  ``gaussian``: exp(-((v - c)/w)^2 / 2) with w the centre spacing, outer two shoulders.

Rule k = 6 i + j is ``IF sigma is A_i AND sigma_dot is B_j``, with the product t-norm.
Because the outer sets are shoulders, at least one rule fires with degree >= some positive
number for every finite input, so the normalised regressor xi (eq. 6) is always defined and
sums to 1: no division by zero, no NaN, also for inputs of +-1e12.
"""

from __future__ import annotations

import math

from controller.params import FuzzyParams

N_SIGMA_SETS = 2
N_SIGMA_DOT_SETS = 6
N_RULES = N_SIGMA_SETS * N_SIGMA_DOT_SETS


class FuzzyRegressor:
    """Computes xi(sigma, sigma_dot), the normalised firing strengths of the 12 rules."""

    def __init__(self, params: FuzzyParams = FuzzyParams()):
        self.sigma_range = params.sigma_range
        r = params.sigma_dot_range_per_s
        self.spacing = 2.0 * r / (N_SIGMA_DOT_SETS - 1)
        self.centres = [-r + j * self.spacing for j in range(N_SIGMA_DOT_SETS)]
        self.shape = params.shape
        self._sigma_dot_memberships = (
            self._triangles if params.shape == "triangular" else self._gaussians
        )

    def sigma_memberships(self, sigma: float) -> tuple[float, float]:
        """Degrees of N and P for sigma (a linear partition of unity)."""
        p = 0.5 * (sigma / self.sigma_range + 1.0)
        p = 0.0 if p < 0.0 else 1.0 if p > 1.0 else p
        return 1.0 - p, p

    def sigma_dot_memberships(self, sigma_dot: float) -> list[float]:
        """Degrees of the six sets on sigma_dot."""
        return self._sigma_dot_memberships(sigma_dot)

    def _triangles(self, v: float) -> list[float]:
        mu = [0.0] * N_SIGMA_DOT_SETS
        c0 = self.centres[0]
        u = (v - c0) / self.spacing  # position in units of the spacing, 0..5 inside
        if u <= 0.0:
            mu[0] = 1.0
        elif u >= N_SIGMA_DOT_SETS - 1:
            mu[-1] = 1.0
        else:
            j = int(u)
            frac = u - j
            mu[j] = 1.0 - frac
            mu[j + 1] = frac
        return mu

    def _gaussians(self, v: float) -> list[float]:
        w = self.spacing
        mu = []
        last = N_SIGMA_DOT_SETS - 1
        for j, c in enumerate(self.centres):
            if (j == 0 and v <= c) or (j == last and v >= c):
                mu.append(1.0)
            else:
                z = (v - c) / w
                mu.append(math.exp(-0.5 * z * z) if abs(z) < 38.0 else 0.0)
        return mu

    def __call__(self, sigma: float, sigma_dot: float) -> list[float]:
        """The regressor xi of eq. (6): 12 numbers in [0, 1] that sum to 1."""
        a = self.sigma_memberships(sigma)
        b = self._sigma_dot_memberships(sigma_dot)
        firing = [ai * bj for ai in a for bj in b]  # eq. (5), product t-norm
        total = 0.0  # summed as in defuzzify
        for f in firing:
            total += f
        return [f / total for f in firing]


def defuzzify(theta: list[float], xi: list[float]) -> float:
    """Centre-of-average output theta^T xi, eq. (6).

    Summed rule by rule from 0.0 in plain double arithmetic, not with ``sum()``, which
    compensates rounding from Python 3.12 on: ``Afsmc.step`` adds the same terms in the same
    order, so both agree bit for bit on every Python version.
    """
    out = 0.0
    for t, x in zip(theta, xi):
        out += t * x
    return out
