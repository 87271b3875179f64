"""Derivatives from sampled signals: the bus carries position and angle, not velocities.

``FilteredDifference`` is a backward difference followed by a first-order low-pass,
the discrete form (matched pole) of the "dirty derivative" s / (tau s + 1):

    d[k] = a d[k-1] + (1 - a) (y[k] - y[k-1]) / T,   a = exp(-T / tau)

tau = 0 gives the plain backward difference (half a sample of lag; with 1 um quantisation at
1 kHz its noise is 1 mm/s). The first sample yields 0: the crane starts at rest (docs/paper.md).
The velocities use it on x and phi; sigma_dot uses it on sigma (docs/paper.md,
"sigma_dot").
"""

from __future__ import annotations

import math


class FilteredDifference:
    """Estimates dy/dt of a signal sampled every ``period_s``."""

    def __init__(self, period_s: float, tau_s: float = 0.0):
        self.period_s = period_s
        self.a = math.exp(-period_s / tau_s) if tau_s > 0.0 else 0.0
        self.reset()

    def reset(self) -> None:
        self._last: float | None = None
        self.value = 0.0

    def update(self, y: float) -> float:
        """Feed sample y[k]; returns the derivative estimate d[k]."""
        if self._last is not None:
            raw = (y - self._last) / self.period_s
            self.value = self.a * self.value + (1.0 - self.a) * raw
        self._last = y
        return self.value
