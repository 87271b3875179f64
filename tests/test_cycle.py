"""The fixed-cycle timer: ticks at t0 + k * period, lateness, skipping (fake clock)."""

import pytest

from hil.cycle import CycleTimer, FakeClock


class LateClock(FakeClock):
    """Wakes ``late_s`` after every deadline, as a loaded machine does."""

    def __init__(self, late_s):
        super().__init__(10.0)
        self.late_s = late_s

    def sleep_until(self, deadline):
        self.t = max(self.t, deadline + self.late_s)


def test_ticks_are_on_the_grid_and_do_not_drift():
    clock = LateClock(30e-6)
    timer = CycleTimer(1e-3, clock)
    timer.start()
    ticks = [timer.wait() for _ in range(1000)]
    assert [t.index for t in ticks] == list(range(1000))
    assert ticks[-1].due == pytest.approx(10.0 + 999e-3, abs=1e-12)  # no accumulated lateness
    assert all(t.lateness_s == pytest.approx(30e-6) for t in ticks)
    assert timer.skipped == 0


def test_a_tick_more_than_a_period_late_is_skipped_not_burst():
    clock = FakeClock(0.0)
    timer = CycleTimer(1e-3, clock)
    timer.start()
    assert timer.wait().index == 0
    clock.advance(3.5e-3)  # the loop stalled
    tick = timer.wait()
    assert tick.index == 3 and tick.lateness_s == pytest.approx(0.5e-3)
    assert timer.skipped == 2
    assert timer.wait().index == 4


def test_then_is_called_at_each_tick_before_the_wait_returns_with_the_tick_it_returns():
    """``wait(then)``: the node's SYNC goes from inside the timer, before the tick's object is
    made; after a stall, with the tick the timer skipped to."""
    clock = LateClock(20e-6)
    timer = CycleTimer(1e-3, clock)
    timer.start()
    calls = []
    ticks = []
    for i in range(3):
        if i == 2:
            clock.advance(3.5e-3)  # a stall: ticks 2 and 3 are skipped
        ticks.append(timer.wait(lambda k, due: calls.append((k, due, clock.t))))
    assert [(k, due) for k, due, _ in calls] == [(t.index, t.due) for t in ticks]
    assert [t.index for t in ticks] == [0, 1, 4] and timer.skipped == 2
    assert all(t >= due for _, due, t in calls)  # at the tick, never before it
    assert timer.wait().index == 5  # without then: as before
