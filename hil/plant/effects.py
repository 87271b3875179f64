"""What the drive and its encoders do to the signals, modelled once for MIL and HIL alike.

- Encoders and frames carry integers: position in encoder increments, angle in measuring
  units, force in per mille of the rated force. ``quantise`` is the same round-to-nearest
  the frame codec applies, so a MIL run and a lockstep HIL run see identical numbers.
- The drive applies a target at the SYNC after it arrived, or ``drive.delay_cycles`` SYNCs
  later: ``CommandDelay``.
- The drive clips the applied force to +-force_limit_n.
"""

from __future__ import annotations

from collections import deque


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
