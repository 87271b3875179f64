"""Derivatives from sampled signals: the bus carries position and angle, not velocities.

``FilteredDifference`` is a backward difference followed by a first-order low-pass,
the discrete form (matched pole) of the "dirty derivative" s / (tau s + 1):

    d[k] = a d[k-1] + (1 - a) (y[k] - y[k-1]) / T,   a = exp(-T / tau)

tau = 0 gives the plain backward difference (half a sample of lag; with 1 um quantisation at
1 kHz its noise is 1 mm/s). The first sample yields 0: the crane starts at rest (docs/paper.md).
A sample that never came (a lost frame) is ``skip``-ped: the next difference spans the n
periods since the last sample, and the low-pass decays over them,
d = a^n d + (1 - a^n) (y - y_last) / (n T); a held value fed as a new sample would make a
difference of 0 and then one of n samples' worth in one period, a spike.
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
        self._periods = 1  # since the last sample
        self.value = 0.0

    def update(self, y: float) -> float:
        """Feed sample y[k]; returns the derivative estimate d[k]."""
        if self._last is not None:
            if self._periods == 1:
                raw = (y - self._last) / self.period_s
                self.value = self.a * self.value + (1.0 - self.a) * raw
            else:  # samples were skipped: over the n periods since the last one
                n, self._periods = self._periods, 1
                a = self.a ** n
                raw = (y - self._last) / (n * self.period_s)
                self.value = a * self.value + (1.0 - a) * raw
        self._last = y
        return self.value

    def skip(self, periods: int = 1) -> None:
        """No sample for ``periods`` periods: the next ``update`` spans them."""
        if self._last is not None:
            self._periods += periods
