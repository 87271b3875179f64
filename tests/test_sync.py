"""The drive's SYNC consumer (``hil.drive.sync``) alone: which SYNCs step the crane, and by
how many slots; the drive's own tests (tests/test_drive.py) run it behind the frames."""

import pytest

from hil.drive.sync import SyncGate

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


def test_realtime_a_jump_must_come_as_late_as_its_lost_slots():
    g = gate(lockstep=False)
    feed(g, [(10, 0.0, True)])
    assert feed(g, [(13, 0.0009, True)]) == [(0, 0, ["sync_out_of_order"], False)]
    assert feed(g, [(13, 0.0021, True)]) == [(3, 2, [], False)]  # two ticks skipped
    assert feed(g, [(14, 0.0023, False)]) == [(1, 0, [], False)]  # the next: whenever it comes


@pytest.mark.parametrize("lockstep", [True, False])
def test_before_time_zero_only_repeats_and_old_syncs_are_refused(lockstep):
    g = gate(lockstep)
    assert feed(g, [(1, 0.0, False), (9, 0.0, False), (9, 0.0, False), (3, 0.0, False)],
                stepping=False) == [
        (1, 0, [], False), (1, 0, [], False), (0, 0, ["sync_repeated"], False),
        (0, 0, ["sync_out_of_order"], False)]
