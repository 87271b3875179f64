"""Controller parameters as frozen dataclasses; the defaults are the paper's (Sec. IV).

Field names carry units. Each field may carry a validation rule in its metadata
(``rule(">", 0)``), which ``hil.config`` checks when it loads YAML; this module only declares
them, so the controller stays free of any I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


def rule(op: str, bound: Any = None, *, default: Any) -> Any:
    """A dataclass field with a validation rule: op is one of > >= < <= in."""
    return field(default=default, metadata={"rule": (op, bound)})


def nested(cls: type) -> Any:
    return field(default_factory=cls)


@dataclass(frozen=True)
class SurfaceParams:
    """Sliding surface eq. (8): sigma = a_a e_a' + a_u e_u' + l_a e_a + l_u e_u."""

    alpha_a: float = rule(">", 0, default=1.0)
    alpha_u: float = 0.5
    lambda_a_per_s: float = rule(">", 0, default=40.0)
    lambda_u_per_s: float = -10.0


@dataclass(frozen=True)
class FuzzyParams:
    """Fuzzy partitions of Fig. 2 (not printed in the paper; our choice, see fuzzy.py).

    ``sigma_range``: the two sets on sigma ramp between -range and +range.
    ``sigma_dot_range``: the six sets on sigma_dot have centres spread evenly over
    [-range, +range]; the outer two are shoulders.
    """

    shape: str = rule("in", ("triangular", "gaussian"), default="triangular")
    sigma_range: float = rule(">", 0, default=1.0)
    sigma_dot_range_per_s: float = rule(">", 0, default=20.0)


@dataclass(frozen=True)
class AdaptationParams:
    """Adaptive laws eq. (18) with the projection bounds of eq. (7) / (17)."""

    gamma_f: float = rule(">", 0, default=5000.0)
    gamma_g: float = rule(">", 0, default=1000.0)
    theta_f_min: float = -200.0
    theta_f_max: float = 200.0
    theta_g_min: float = rule(">", 0, default=50.0)
    theta_g_max: float = 150.0
    # Initial centroids: not given by the paper; zero for f, the middle of the band for g.
    theta_f0: float = 0.0
    theta_g0: float = 100.0
    # An ablation: false keeps theta at theta0 (eq. (18) off), the law a fixed fuzzy SMC; at
    # the paper's bounds w stays small (docs/reproduction.md) and this tells how much.
    enabled: bool = True

    def check(self) -> list[str]:
        """Cross-field rules, as ``field (=value) must ...`` messages."""
        problems = []
        for name in ("f", "g"):
            lo, hi = getattr(self, f"theta_{name}_min"), getattr(self, f"theta_{name}_max")
            start = getattr(self, f"theta_{name}0")
            if not lo < hi:
                problems.append(f"theta_{name}_max (={hi}) must be > theta_{name}_min (={lo})")
            elif not lo <= start <= hi:
                problems.append(f"theta_{name}0 (={start}) must be within [{lo}, {hi}]")
        return problems


@dataclass(frozen=True)
class SwitchingParams:
    """The switching term: the paper's ``K sign(sigma)`` or a boundary layer ``K sat(sigma/Phi)``."""

    kind: str = rule("in", ("sign", "sat"), default="sign")
    boundary_layer: float = rule(">", 0, default=0.05)


@dataclass(frozen=True)
class EstimatorParams:
    """Velocity and sigma_dot estimation from sampled signals (see estimator.py).

    A time constant of 0 means the plain backward difference.
    """

    velocity_tau_s: float = rule(">=", 0, default=0.0)
    sigma_dot_tau_s: float = rule(">=", 0, default=0.005)


@dataclass(frozen=True)
class NominalModel:
    """The model the SMC baseline eq. (12) uses, and the default lower bound of g."""

    M_kg: float = rule(">", 0, default=2.70)
    m_kg: float = rule(">", 0, default=2.24)
    l_m: float = rule(">", 0, default=0.795)
    g0_m_per_s2: float = rule(">", 0, default=9.8065)


@dataclass(frozen=True)
class ControllerParams:
    """Everything the control law needs; ``kind`` picks AFSMC eq. (22) or SMC eq. (12)."""

    kind: str = rule("in", ("afsmc", "smc"), default="afsmc")
    period_s: float = rule(">", 0, default=1e-3)
    mu_per_s: float = rule(">", 0, default=250.0)
    switching_gain_n: float = rule(">=", 0, default=100.0)
    # g_ of eq. (22); None means 1/(M+m) of the nominal model (docs/paper.md, printed error 3).
    g_lower_per_kg: float | None = None
    surface: SurfaceParams = nested(SurfaceParams)
    fuzzy: FuzzyParams = nested(FuzzyParams)
    adaptation: AdaptationParams = nested(AdaptationParams)
    switching: SwitchingParams = nested(SwitchingParams)
    estimator: EstimatorParams = nested(EstimatorParams)
    nominal: NominalModel = nested(NominalModel)
    # The SMC baseline's own gains (eq. 12); None: mu_per_s and switching_gain_n above, the
    # paper's comparison, where both laws share them.
    smc_mu_per_s: float | None = rule(">", 0, default=None)
    smc_switching_gain_n: float | None = rule(">=", 0, default=None)

    @property
    def g_lower(self) -> float:
        if self.g_lower_per_kg is not None:
            return self.g_lower_per_kg
        return 1.0 / (self.nominal.M_kg + self.nominal.m_kg)
