"""The drive's SYNC consumer (``hil.drive.sync``) alone: which SYNCs step the crane, and by
how many slots; the drive's own tests (tests/test_drive.py) run it behind the frames."""

import pytest

from hil.drive.sync import RATE_WINDOW, SyncGate
from hil.drive.watchdog import Watchdog

T = 1e-3


def gate(lockstep=True, overflow=240):
    return SyncGate(T, lockstep, lambda: overflow)


def feed(g, syncs, stepping=True):
    """(counter, wall time, an RPDO came since the last SYNC taken) in order; returns
    [(slots, lost, rejected kinds, held)]."""
    out = []
    for counter, now, rpdo in syncs:
        v = g.judge(counter, now, stepping, rpdo)
        out.append((v.slots, v.lost, [k for k, _ in v.rejected], bool(v.held)))
    return out


def test_a_source_unlike_the_masters_or_a_counter_out_of_range_steps_nothing():
    g = gate()
    assert feed(g, [(5, 0.0, True), (None, 1e-3, True), (0, 2e-3, True), (241, 3e-3, True),
                    (6, 4e-3, True)]) == [
        (1, 0, [], False), (0, 0, ["sync_other_source"], False),
        (0, 0, ["sync_invalid"], False), (0, 0, ["sync_invalid"], False), (1, 0, [], False)]
    g = gate(lockstep=False)  # a master without counter: one with a counter is a second one
    assert feed(g, [(None, 0.0, True), (7, 1e-3, True)])[1][2] == ["sync_other_source"]


def test_lockstep_a_jump_before_the_slots_rpdo_is_a_second_sources():
    g = gate()
    feed(g, [(10, 0.0, True)])
    assert feed(g, [(30, 0.0, False), (11, 0.0, True)]) == [
        (0, 0, ["sync_out_of_order"], False), (1, 0, [], False)]


def test_lockstep_a_jump_after_the_rpdo_waits_for_the_next_sync():
    g = gate()
    feed(g, [(10, 0.0, True)])
    # SYNC 11 lost: 12 is held, and 13, which follows it, takes both slots (11 lost)
    assert feed(g, [(12, 0.0, True), (13, 0.0, True)]) == [(0, 0, [], True), (3, 1, [], False)]
    # a second master's 40 is held; the master's 14 follows 13: 40 was not the master's
    assert feed(g, [(40, 0.0, True), (40, 0.0, True), (14, 0.0, True)]) == [
        (0, 0, [], True), (0, 0, ["sync_repeated"], False),
        (1, 0, ["sync_unconfirmed"], False)]
    assert g.last_counter == 14


def test_lockstep_without_rpdos_before_its_syncs_a_jump_is_taken_at_once():
    g = gate()  # a master that does not pair an RPDO with each SYNC (tests/test_drive.py)
    assert feed(g, [(238, 0.0, False), (239, 0.0, False), (2, 0.0, False)]) == [
        (1, 0, [], False), (1, 0, [], False), (3, 2, [], False)]


def test_realtime_a_jump_is_taken_whenever_it_comes_with_its_lost_slots_counted():
    g = gate(lockstep=False)
    feed(g, [(10, 0.0, True)])
    assert feed(g, [(13, 0.0009, True)]) == [(3, 2, [], False)]  # two ticks skipped, early
    assert feed(g, [(14, 0.0019, False)]) == [(1, 0, [], False)]  # the next: whenever it comes
    assert g.last_counter == 14 and g.last_wall == 0.0019


def test_realtime_the_masters_sequence_after_a_stall_never_locks_it_out():
    """Issue 16: one SYNC late by 1.8 ms, then one skipped tick. The gate used to reject
    every later SYNC ("too soon for N lost slot(s), a second source's": a rejected SYNC never
    moved its reference) and the watchdog tripped 3.6 ms later. Each is taken now, the
    skipped slot counted, and the reference moves with each: no trip."""
    g = gate(lockstep=False)
    w = Watchdog(cycles=3, sync_timeout_s=3.5 * T)
    syncs = [(10, 0.0, True), (11, 2.8e-3, True), (13, 3.0e-3, True)]
    syncs += [(13 + k, 3.0e-3 + k * T, True) for k in range(1, 20)]
    out = feed(g, syncs)
    assert [o[0] for o in out] == [1, 1, 2] + [1] * 19
    assert sum(o[1] for o in out) == 1 and not any(o[2] for o in out)
    assert g.last_counter == 32 and g.last_wall == pytest.approx(22e-3)
    for now in (3.0e-3 + 3.6e-3, 23e-3, 25e-3):  # idle wake-ups between and after
        assert not w.on_idle(now, g.last_wall if now > 22e-3 else 6.0e-3)
    assert g.jitter_max_s == pytest.approx(1.8e-3)  # measured, not a reason to drop


def test_realtime_without_a_counter_every_sync_steps_and_its_jitter_is_measured():
    """canopen's SyncProducer (a Python thread): SYNCs with jitter of milliseconds. Each is
    taken (the old gate dropped those less than half a period after the last one: 1,239 of
    7,381 in issue 16); the slots follow the wall time, at least one per SYNC."""
    period = 5e-3
    g = SyncGate(period, False, lambda: 0)
    offsets = [0.0, 0.3e-3, -2.8e-3, 1.9e-3, -1.0e-3, 0.0, 2.0e-3, -2.0e-3, 0.5e-3, 0.0]
    times = [k * period + off for k, off in enumerate(offsets)]
    out = feed(g, [(None, t, False) for t in times])
    assert all(o[0] >= 1 and not o[2] for o in out)
    assert g.last_wall == times[-1]
    # the largest: 4 ms (2 ms late, then 2 ms early: 1 ms after it, one slot of 5)
    assert g.jitter_max_s == pytest.approx(4.0e-3) and 0.0 < g.jitter_rms_s <= g.jitter_max_s


def test_realtime_without_a_counter_a_rate_far_from_the_period_is_reported():
    """A second master without counter: its SYNCs step the drive too (nothing tells them
    apart), and the rate, twice the expected one, is reported once per window."""
    g = SyncGate(T, False, lambda: 0)
    times = sorted([k * T for k in range(3 * RATE_WINDOW)]
                   + [k * T + 0.37e-3 for k in range(3 * RATE_WINDOW)])
    rates = [g.judge(None, t, True, True).rate for t in times]
    reported = [r for r in rates if r]
    assert 2 <= len(reported) <= 3 and "where 0x1006 expects 1000 us" in reported[0]
    g = SyncGate(T, False, lambda: 0)  # the master alone, with jitter: nothing reported
    assert not any(g.judge(None, k * T + (0.3e-3 if k % 7 == 0 else 0.0), True, True).rate
                   for k in range(3 * RATE_WINDOW))


@pytest.mark.parametrize("lockstep", [True, False])
def test_before_time_zero_only_repeats_and_old_syncs_are_refused(lockstep):
    g = gate(lockstep)
    assert feed(g, [(1, 0.0, False), (9, 0.0, False), (9, 0.0, False), (3, 0.0, False)],
                stepping=False) == [
        (1, 0, [], False), (1, 0, [], False), (0, 0, ["sync_repeated"], False),
        (0, 0, ["sync_out_of_order"], False)]
