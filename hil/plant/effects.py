"""What the drive and its encoders do to the signals, modelled once for MIL and HIL alike.

- Encoders and frames carry integers: position in encoder increments, angle in measuring
  units, force in per mille of the rated force. ``quantise`` is the same round-to-nearest
  the frame codec applies, so a MIL run and a lockstep HIL run see identical numbers.
- The drive applies a target at the SYNC after it arrived, or ``drive.delay_cycles`` SYNCs
  later: ``CommandDelay``.
- The drive clips the applied force to +-force_limit_n.
- Ablations (issue 19), off by default: the drive's force loop as a lag and a rate limit
  (``Actuator``, ``drive.actuator``), noise on the measured position and angle
  (``SensorNoise``, ``sensors.noise``).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np


def quantise(value: float, resolution: float) -> float:
    """The value a frame carries: round(value / resolution) * resolution."""
    return round(value / resolution) * resolution


def clip(value: float, limit: float) -> float:
    return limit if value > limit else -limit if value < -limit else value


class CommandDelay:
    """A FIFO of ``cycles`` commands: ``push(u[k])`` returns u[k - cycles] (0 before start)."""

    def __init__(self, cycles: int):
        self.cycles = cycles
        self._queue: deque[float] = deque([0.0] * cycles)

    def push(self, command: float) -> float:
        if self.cycles == 0:
            return command
        self._queue.append(command)
        return self._queue.popleft()

    def clear(self) -> None:
        """Back to the start: 0 for the next ``cycles`` pushes."""
        if self.cycles and any(self._queue):
            self._queue = deque([0.0] * self.cycles)


class Actuator:
    """The drive's force loop as a first-order lag (``lag_s``, 0: none) and a rate limit
    (``rate_limit_n_per_s``, 0: none) on the applied force, stepped once per period
    ``period_s`` from the force the drive would apply (clipped). Both off: the force passes
    unchanged, bit for bit. The lag is exact for a force held over the period:
    y[k] = y[k-1] + (1 - exp(-T / lag)) (F[k] - y[k-1]); the step is then limited to
    +-rate_limit T. The MIL run and the drive step it alike, from 0 N at time zero."""

    def __init__(self, lag_s: float, rate_limit_n_per_s: float, period_s: float):
        self.gain = 1.0 - math.exp(-period_s / lag_s) if lag_s > 0 else 1.0
        self.max_step_n = rate_limit_n_per_s * period_s if rate_limit_n_per_s > 0 else math.inf
        self.off = lag_s <= 0 and rate_limit_n_per_s <= 0
        self.force_n = 0.0

    @classmethod
    def of(cls, params, period_s: float) -> Actuator:
        """From a scenario's ``drive.actuator`` (lag_s, rate_limit_n_per_s)."""
        return cls(params.lag_s, params.rate_limit_n_per_s, period_s)

    def apply(self, force_n: float) -> float:
        """The force in effect over this period, [N]."""
        if self.off:
            return force_n
        y = self.force_n
        self.force_n = y = y + clip(self.gain * (force_n - y), self.max_step_n)
        return y

    def reset(self) -> None:
        """Back to 0 N (the drive disabled: its force loop starts again from rest)."""
        self.force_n = 0.0


class SensorNoise:
    """Additive noise on the measured position [m] and angle [rad], one sample per cycle, from
    ``seed``: white, or with ``bandwidth_hz`` > 0 band-limited (a second-order Butterworth
    low-pass of white noise, scaled to the std given). Added before the encoders quantise, in
    the MIL run and in the drive alike, so both see the same numbers. A std of 0: that
    channel unchanged, bit for bit."""

    def __init__(self, position_std_m: float, angle_std_rad: float, bandwidth_hz: float,
                 seed: int, period_s: float, n_cycles: int):
        self.off = position_std_m <= 0 and angle_std_rad <= 0
        n = 1 if self.off else max(n_cycles, 1)  # off: no grid held (a day at 1 kHz: GBs)
        rng = np.random.default_rng(seed)
        # both channels drawn whatever their std: one's noise never depends on the other's
        white = rng.standard_normal((2, n + _SETTLE))
        self.x_m, self.phi_rad = (_shaped(w, bandwidth_hz, period_s)[-n:] * std
                                  for w, std in zip(white, (position_std_m, angle_std_rad)))
        self._x, self._phi = self.x_m.tolist(), self.phi_rad.tolist()
        self._last = n - 1

    @classmethod
    def of(cls, params, period_s: float, n_cycles: int) -> SensorNoise:
        """From a scenario's ``sensors.noise`` (position_std_m, angle_std_rad, bandwidth_hz,
        seed)."""
        return cls(params.position_std_m, params.angle_std_rad, params.bandwidth_hz,
                   params.seed, period_s, n_cycles)

    def measured(self, k: int, x_m: float, phi_rad: float) -> tuple[float, float]:
        """(x, phi) as the sensors give them at cycle ``k`` (clamped to the run's cycles)."""
        if self.off:
            return x_m, phi_rad
        k = 0 if k < 0 else self._last if k > self._last else k
        return x_m + self._x[k], phi_rad + self._phi[k]


_SETTLE = 2000  # samples the low-pass runs before the first one used


def _shaped(white: np.ndarray, bandwidth_hz: float, period_s: float) -> np.ndarray:
    """Unit-variance noise: ``white`` as it is, or low-passed and rescaled to std 1."""
    if bandwidth_hz <= 0:
        return white
    from scipy.signal import butter, lfilter

    b, a = butter(2, min(bandwidth_hz * 2.0 * period_s, 0.99))
    shaped = lfilter(b, a, white)
    return shaped / np.std(shaped[_SETTLE:]) if len(shaped) > _SETTLE + 1 else shaped
