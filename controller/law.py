"""What both sliding-mode laws share: estimation of the unmeasured signals from the samples.

A law's ``step`` takes the sampled position and angle and the reference at sample k and
returns the force command u[k]; it leaves its internals in attributes, for recording.
``last`` is one ``Sample`` that every step overwrites (a new object per step would cost the
1 kHz loop an allocation): whoever keeps the internals of several steps copies them.
"""

from __future__ import annotations

from dataclasses import dataclass

from controller.estimator import FilteredDifference
from controller.params import ControllerParams
from controller.surface import sliding_terms


@dataclass
class Sample:
    """The internals of one step, kept for recording (SI units); a law has one, ``last``,
    which every step overwrites."""

    x_dot: float = 0.0
    phi_dot: float = 0.0
    sigma: float = 0.0
    sigma_dot: float = 0.0
    qr_ddot: float = 0.0
    switching_n: float = 0.0
    w_n: float = 0.0
    force_n: float = 0.0


class SlidingModeLaw:
    """Base class: velocity, sigma and sigma_dot estimation at the control period.

    ``adaptive_names`` and ``adaptive_values()`` are the law's adaptive parameters (none for
    a fixed law), so whoever records a law needs to know nothing of its kind.
    """

    adaptive_names: tuple[str, ...] = ()

    def __init__(self, params: ControllerParams):
        self.params = params
        est = params.estimator
        self._x_dot = FilteredDifference(params.period_s, est.velocity_tau_s)
        self._phi_dot = FilteredDifference(params.period_s, est.velocity_tau_s)
        self._sigma_dot = FilteredDifference(params.period_s, est.sigma_dot_tau_s)
        sp = params.surface
        self._surface = (sp.alpha_a, sp.alpha_u, sp.lambda_a_per_s, sp.lambda_u_per_s)
        self.last = Sample()

    def reset(self) -> None:
        self.reset_estimates()
        self.last = Sample()

    def hold(self, periods: int = 1) -> None:
        """No sample for ``periods`` periods (lost frames): the law is not stepped (its
        caller holds the last command), and the next step's estimates span the gap."""
        for f in (self._x_dot, self._phi_dot, self._sigma_dot):
            f.skip(periods)

    def reset_estimates(self) -> None:
        """Forget the samples the estimates are made of (after a gap in the measurements:
        the next sample gives no velocity); the adaptive parameters stay."""
        for f in (self._x_dot, self._phi_dot, self._sigma_dot):
            f.reset()

    def _estimate(self, x_m: float, phi_rad: float, x_d: float, x_d_dot: float,
                  x_d_ddot: float) -> Sample:
        """Fills the estimates of ``last`` (overwriting the previous step's) and returns it.

        Velocities and sigma_dot by ``FilteredDifference``; sigma and qr'' by eq. (9), the
        operations of ``sliding_terms`` written out here (``_estimate_reference`` calls it).
        """
        s = self.last
        a_a, a_u, l_a, l_u = self._surface
        s.x_dot = x_dot = self._x_dot.update(x_m)
        s.phi_dot = phi_dot = self._phi_dot.update(phi_rad)
        qr_dot = a_a * x_d_dot - l_a * (x_m - x_d) - l_u * phi_rad  # eq. (9)
        s.sigma = sigma = a_a * x_dot + a_u * phi_dot - qr_dot
        s.qr_ddot = a_a * x_d_ddot - l_a * (x_dot - x_d_dot) - l_u * phi_dot
        s.sigma_dot = self._sigma_dot.update(sigma)
        return s

    def _estimate_reference(self, x_m: float, phi_rad: float, x_d: float, x_d_dot: float,
                            x_d_ddot: float) -> Sample:
        """``_estimate`` with ``sliding_terms``: equal to it bit for bit."""
        s = self.last
        s.x_dot = self._x_dot.update(x_m)
        s.phi_dot = self._phi_dot.update(phi_rad)
        s.sigma, s.qr_ddot = sliding_terms(self.params.surface, x_m, phi_rad, s.x_dot, s.phi_dot,
                                           x_d, x_d_dot, x_d_ddot)
        s.sigma_dot = self._sigma_dot.update(s.sigma)
        return s

    def adaptive_values(self) -> tuple[float, ...]:
        """The current adaptive parameters, in the order of ``adaptive_names``."""
        return ()

    def step(self, x_m: float, phi_rad: float, x_d: float, x_d_dot: float,
             x_d_ddot: float) -> float:
        raise NotImplementedError
