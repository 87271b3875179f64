"""Reference trajectories x_d(t) with their first two derivatives (the paper gives none).

Each profile is a callable ``ref(t_s) -> (x_d_m, x_d_dot_m_per_s, x_d_ddot_m_per_s2)``:

- ``Quintic``: rest-to-rest move from x0 to x1 in ``duration_s``, starting at ``start_s``,
  minimum-jerk polynomial 10 s^3 - 15 s^4 + 6 s^5;
- ``Trapezoid``: rest-to-rest move with limited velocity and acceleration (triangular when
  the distance is too short to reach v_max);
- ``Sine``: offset + amplitude sin(2 pi f t + phase);
- ``Waypoints``: rest-to-rest quintic moves through (t_i, x_i), holding between them.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from controller.params import rule

RefSample = tuple[float, float, float]


@dataclass(frozen=True)
class Quintic:
    x0_m: float = 0.0
    x1_m: float = 1.0
    start_s: float = 0.0
    duration_s: float = rule(">", 0, default=4.0)

    def __call__(self, t_s: float) -> RefSample:
        T = self.duration_s
        s = (t_s - self.start_s) / T
        d = self.x1_m - self.x0_m
        if s <= 0.0:
            return self.x0_m, 0.0, 0.0
        if s >= 1.0:
            return self.x1_m, 0.0, 0.0
        s2 = s * s
        s3 = s2 * s
        pos = self.x0_m + d * s3 * (10.0 - 15.0 * s + 6.0 * s2)
        vel = d * 30.0 * s2 * (1.0 - 2.0 * s + s2) / T
        acc = d * 60.0 * s * (1.0 - 3.0 * s + 2.0 * s2) / (T * T)
        return pos, vel, acc


@dataclass(frozen=True)
class Trapezoid:
    x0_m: float = 0.0
    x1_m: float = 1.0
    start_s: float = 0.0
    v_max_m_per_s: float = rule(">", 0, default=0.5)
    a_max_m_per_s2: float = rule(">", 0, default=0.5)

    def _phases(self) -> tuple[float, float, float]:
        """(peak velocity, acceleration time, cruise time) for |distance|."""
        dist = abs(self.x1_m - self.x0_m)
        a, v = self.a_max_m_per_s2, self.v_max_m_per_s
        if dist * a < v * v:  # never reaches v_max: triangular profile
            v = math.sqrt(dist * a)
        t_acc = v / a
        t_cruise = (dist - v * t_acc) / v if v > 0.0 else 0.0
        return v, t_acc, t_cruise

    def __call__(self, t_s: float) -> RefSample:
        sign = 1.0 if self.x1_m >= self.x0_m else -1.0
        v, t_acc, t_cruise = self._phases()
        a = self.a_max_m_per_s2
        t = t_s - self.start_s
        if t <= 0.0 or v == 0.0:
            return self.x0_m, 0.0, 0.0
        if t < t_acc:
            return self.x0_m + sign * 0.5 * a * t * t, sign * a * t, sign * a
        d_acc = 0.5 * a * t_acc * t_acc
        if t < t_acc + t_cruise:
            return self.x0_m + sign * (d_acc + v * (t - t_acc)), sign * v, 0.0
        td = t - t_acc - t_cruise
        if td < t_acc:
            pos = d_acc + v * t_cruise + v * td - 0.5 * a * td * td
            return self.x0_m + sign * pos, sign * (v - a * td), -sign * a
        return self.x1_m, 0.0, 0.0


@dataclass(frozen=True)
class Sine:
    offset_m: float = 0.0
    amplitude_m: float = 0.5
    frequency_hz: float = 0.1
    phase_rad: float = 0.0

    def __call__(self, t_s: float) -> RefSample:
        w = 2.0 * math.pi * self.frequency_hz
        arg = w * t_s + self.phase_rad
        a = self.amplitude_m
        return (self.offset_m + a * math.sin(arg), a * w * math.cos(arg),
                -a * w * w * math.sin(arg))


@dataclass(frozen=True)
class Waypoints:
    """Quintic rest-to-rest moves: from (t_i, x_i) the trolley moves to x_{i+1},
    arriving at t_{i+1}; before t_0 and after the last point it holds."""

    points: tuple[tuple[float, float], ...] = ((0.0, 0.0), (4.0, 1.0))

    def __post_init__(self):
        if len(self.points) < 2:
            raise ValueError("waypoints need at least two (t_s, x_m) points")
        times = [float(p[0]) for p in self.points]
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError("waypoint times must increase strictly")
        moves = [Quintic(float(xa), float(xb), float(ta), float(tb) - float(ta))
                 for (ta, xa), (tb, xb) in zip(self.points, self.points[1:])]
        object.__setattr__(self, "_times", times)
        object.__setattr__(self, "_moves", moves)

    def __call__(self, t_s: float) -> RefSample:
        i = bisect.bisect_right(self._times, t_s) - 1
        i = min(max(i, 0), len(self._moves) - 1)
        return self._moves[i](t_s)


PROFILES = {"quintic": Quintic, "trapezoid": Trapezoid, "sine": Sine, "waypoints": Waypoints}
