"""The drive's communication watchdog (pure bookkeeping)."""

from hil.drive.watchdog import Watchdog


def test_trips_after_n_syncs_without_rpdo():
    w = Watchdog(cycles=3, sync_timeout_s=0.003)
    assert not w.on_sync(False) and not w.on_sync(False)
    assert w.on_sync(False)
    assert w.tripped and "3 cycles" in w.reason
    assert not w.on_sync(False)  # trips once


def test_an_rpdo_in_time_resets_the_count():
    w = Watchdog(cycles=3, sync_timeout_s=0.003)
    for on_time in (False, False, True, False, False, True):
        assert not w.on_sync(on_time)
    assert not w.tripped


def test_trips_when_sync_stops():
    w = Watchdog(cycles=3, sync_timeout_s=0.003)
    assert not w.on_idle(now=10.0029, last_sync=10.0)
    assert w.on_idle(now=10.0031, last_sync=10.0)
    assert "no SYNC for 3.1 ms" in w.reason
    assert not w.on_idle(now=11.0, last_sync=10.0)
