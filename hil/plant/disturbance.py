"""External disturbances eta_x(t) [N], eta_phi(t) [N m] and the payload schedule m(t) [kg].

The paper gives only bounds, |eta_x| <= 10 N and |eta_phi| <= 20 N m (docs/paper.md). A channel is
a sum of components, clipped to the channel's bound:

- ``sine``: amplitude sin(2 pi f t + phase);
- ``noise``: band-limited Gaussian noise: white noise of unit variance from ``seed``, filtered
  by a second-order Butterworth low-pass at ``bandwidth_hz``, scaled to ``std`` (generated
  once on the control-period grid and held between grid points, so every run of the same
  scenario, MIL or HIL, sees the same values at the same times);
- ``pulse``: rectangular pulses of ``amplitude`` and ``width_s`` every ``period_s`` from
  ``start_s`` (``period_s`` = 0: a single pulse).

Everything here is a pure function of time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controller.params import rule


@dataclass(frozen=True)
class SineComponent:
    amplitude: float = 0.0
    frequency_hz: float = rule(">=", 0, default=1.0)
    phase_rad: float = 0.0


@dataclass(frozen=True)
class NoiseComponent:
    std: float = rule(">=", 0, default=1.0)
    bandwidth_hz: float = rule(">", 0, default=5.0)
    seed: int = 0


@dataclass(frozen=True)
class PulseComponent:
    amplitude: float = 0.0
    start_s: float = rule(">=", 0, default=1.0)
    width_s: float = rule(">", 0, default=0.1)
    period_s: float = rule(">=", 0, default=0.0)


COMPONENTS = {"sine": SineComponent, "noise": NoiseComponent, "pulse": PulseComponent}


@dataclass(frozen=True)
class PayloadChange:
    """From ``at_s`` the mass moves linearly to ``to_kg`` over ``ramp_s`` (0: a step)."""

    at_s: float = rule(">=", 0, default=0.0)
    to_kg: float = rule(">", 0, default=2.24)
    ramp_s: float = rule(">=", 0, default=0.0)


@dataclass(frozen=True)
class PayloadSchedule:
    mass_kg: float = rule(">", 0, default=2.24)
    changes: tuple[PayloadChange, ...] = ()

    def check(self) -> list[str]:
        times = [c.at_s for c in self.changes]
        ends = [c.at_s + c.ramp_s for c in self.changes]
        if any(b < a for a, b in zip(ends, times[1:])):
            return ["changes must be in time order and must not overlap"]
        return []

    def __call__(self, t_s: float) -> float:
        m = self.mass_kg
        for c in self.changes:
            if t_s < c.at_s:
                break
            if c.ramp_s > 0.0 and t_s < c.at_s + c.ramp_s:
                return m + (c.to_kg - m) * (t_s - c.at_s) / c.ramp_s
            m = c.to_kg
        return m


def _butterworth_noise(c: NoiseComponent, period_s: float, n: int) -> np.ndarray:
    from scipy.signal import butter, lfilter

    rng = np.random.default_rng(c.seed)
    white = rng.standard_normal(n + 2000)  # 2000 extra samples let the filter settle
    nyquist = 0.5 / period_s
    b, a = butter(2, min(c.bandwidth_hz / nyquist, 0.99))
    y = lfilter(b, a, white)[2000:]
    scale = np.std(y)
    return y * (c.std / scale) if scale > 0 else y


@dataclass(frozen=True)
class DisturbanceChannel:
    """One disturbance input: the clipped sum of its components."""

    bound: float = rule(">=", 0, default=0.0)
    components: tuple = field(default=(), metadata={"variants": COMPONENTS, "list": True})


class DisturbanceSignal:
    """Evaluates a channel at any time; noise is precomputed on the control-period grid."""

    def __init__(self, channel: DisturbanceChannel, period_s: float, n_points: int):
        """``n_points``: the grid's length (``Scenario.grid_points``); the noise's scale
        depends on it, so runs that must agree (MIL and the drive) take it from there."""
        self.channel = channel
        self.period_s = period_s
        n = n_points
        self.noise = np.zeros(n)
        for c in channel.components:
            if isinstance(c, NoiseComponent) and c.std > 0:
                self.noise += _butterworth_noise(c, period_s, n)
        self._has_noise = bool(np.any(self.noise))
        self._noise_list = self.noise.tolist()

    def on_grid(self, n: int) -> list[float]:
        """The values at t_k = k * period_s for k < n (what the loop would evaluate)."""
        return [self(k * self.period_s) for k in range(n)]

    def __call__(self, t_s: float) -> float:
        total = 0.0
        for c in self.channel.components:
            if isinstance(c, SineComponent):
                total += c.amplitude * math.sin(2.0 * math.pi * c.frequency_hz * t_s + c.phase_rad)
            elif isinstance(c, PulseComponent):
                tau = t_s - c.start_s
                if tau >= 0.0:
                    if c.period_s > 0.0:
                        tau = math.fmod(tau, c.period_s)
                    if tau < c.width_s:
                        total += c.amplitude
        if self._has_noise:
            k = int(t_s / self.period_s + 1e-9)
            total += self._noise_list[min(k, len(self._noise_list) - 1)]
        b = self.channel.bound
        return max(-b, min(b, total))
