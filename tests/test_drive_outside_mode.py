"""A stand-alone drive enabled outside mode 10 (issue 17, "Undetected"): a master (canopen's,
say, that never set the mode) enables the drive in mode 0 and goes away. The drive applies no
force and has no time zero (that is the first SYNC enabled in mode 10), but it is enabled: its
communication watchdog watches the master whatever the mode, as a CiA 402 drive's does. It
trips on SYNC loss (EMCY 0x8700, FAULT), and the drive, which never started a run, ends its
loop. Before, its watchdog was armed only in mode 10: it stayed OPERATION ENABLED without a
master and ended only at the start-up timeout, 60 s after it had started, saying no master
had started it. The drive's whole loop (``DriveNode.run``) on the fake bus and clock."""

import struct

from fakebus import NMT_START, nmt, rpdo, sdo_download, sync
from hil.canopen.cia301 import EMCY_SYNC_LOST
from hil.canopen.cia402 import ENABLE_OPERATION, SHUTDOWN, State
from test_drive import DRIVE_ID, ENCODER_ID, T, make_drive  # noqa: F401

SYNCS = 50  # the master's cycles before it goes away
STARTUP_TIMEOUT_S = 60.0


def _master_then_silence(make_drive, mode: int, keep_running: bool = False):
    """The drive's loop with a master that configures mode ``mode``, enables the drive and
    runs ``SYNCS`` cycles (SYNC and RPDO every period), then sends nothing; returns the node,
    the bus, and when the master's last SYNC came and the loop ended [s after start]."""
    node, bus, clock = make_drive(mode="realtime", duration_s=1.0)
    node.exit_on_disable = not keep_running  # crane-hil drive --keep-running
    t0 = clock.now()
    frames = [sdo_download(node_id, index, sub, value, size)
              for node_id, index, sub, value, size in ((DRIVE_ID, 0x6060, 0, mode, 1),
                                                        (DRIVE_ID, 0x1019, 0, 240, 1),
                                                        (DRIVE_ID, 0x1006, 0, 1000, 4),
                                                        (DRIVE_ID, 0x1400, 2, 1, 1),
                                                        (DRIVE_ID, 0x1800, 2, 1, 1),
                                                        (ENCODER_ID, 0x1800, 2, 1, 1))]
    frames.append(nmt(NMT_START))
    for k in range(1, SYNCS + 1):
        frames += [rpdo(SHUTDOWN if k < 3 else ENABLE_OPERATION, 300), sync(k)]
    bus.inbox.extend(frames)
    recv, heard = bus.recv, []

    def timed_recv(timeout):
        """A frame every 0.5 ms while the master talks, then each wait its whole timeout;
        stopped from outside after 100 s (the drive never ended by itself)."""
        msg = recv(timeout)
        if msg is not None and msg.arbitration_id == 0x080:
            heard.append(clock.now() - t0)
        clock.advance(T / 2 if msg is not None else max(timeout, 1e-4))
        if clock.now() - t0 > 100.0:
            node.stop_event.set()
        return msg

    bus.recv = timed_recv
    node.run(startup_timeout_s=STARTUP_TIMEOUT_S)
    return node, bus, heard[-1], clock.now() - t0


def _emcy_codes(bus) -> list[int]:
    return [struct.unpack("<HB5s", f)[0] for f in bus.frames(0x080 + DRIVE_ID)]


def test_enabled_in_mode_0_the_drive_trips_on_sync_loss_and_ends(make_drive):
    node, bus, last_sync_s, ended_s = _master_then_silence(make_drive, 0)
    assert not node.started and not node.stop_event.is_set()  # no time zero; ended by itself
    assert node.report.watchdog_trips == 1 and EMCY_SYNC_LOST in _emcy_codes(bus)
    assert node.servo.sm.state is State.FAULT
    # no SYNC for 0x2002 = 3 periods + 1/2 of 0x1006 (1 ms): tripped and ended at once
    assert 0.0035 <= ended_s - last_sync_s < 0.01, (last_sync_s, ended_s)
    texts = [e[3] for e in node.report.events if e[2] in ("watchdog", "timeout")]
    assert texts[0].startswith("watchdog tripped: no SYNC for 3.5 ms")
    assert texts[-1] == ("enabled outside mode 10 (0x6060 = 0), no SYNC since: no time zero "
                         "came, the drive ends")
    assert node.recorder.rows == []  # nothing ran: the crane at rest, no row


def test_kept_running_it_trips_and_stays_in_fault_until_its_start_up_timeout(make_drive):
    """``crane-hil drive --keep-running`` serves the bus until stopped: the drive faults, a
    master may reset it; nothing comes, so it ends at the start-up timeout, as before."""
    node, bus, last_sync_s, ended_s = _master_then_silence(make_drive, 0, keep_running=True)
    assert node.report.watchdog_trips == 1 and node.servo.sm.state is State.FAULT
    assert STARTUP_TIMEOUT_S <= ended_s < STARTUP_TIMEOUT_S + 0.2
    assert [e[2] for e in node.report.events][-1] == "timeout"


def test_enabled_in_mode_10_it_trips_as_before_and_runs_on_its_own_timer(make_drive):
    node, bus, last_sync_s, ended_s = _master_then_silence(make_drive, 10)
    assert node.started and node.ended and node.report.watchdog_trips == 1
    assert EMCY_SYNC_LOST in _emcy_codes(bus)
    assert [e[2] for e in node.report.events].count("own_timer") == 1
    assert node.recorder.rows[-1][0] == node.n_cycles - 1  # to the scenario's end


def test_a_drive_never_enabled_still_waits_for_its_start_up_timeout(make_drive):
    """A master that only starts the node and sends SYNCs: the drive was never enabled, so
    nothing watches; it ends at the start-up timeout, as before."""
    node, bus, clock = make_drive(mode="realtime")
    bus.inbox.extend([nmt(NMT_START)] + [sync(k) for k in range(1, 11)])
    t0, recv = clock.now(), bus.recv

    def timed_recv(timeout):
        msg = recv(timeout)
        clock.advance(T if msg is not None else max(timeout, 1e-4))
        if clock.now() - t0 > 100.0:
            node.stop_event.set()
        return msg

    bus.recv = timed_recv
    node.run(startup_timeout_s=STARTUP_TIMEOUT_S)
    assert node.report.watchdog_trips == 0 and not node.stop_event.is_set()
    assert STARTUP_TIMEOUT_S <= clock.now() - t0 < STARTUP_TIMEOUT_S + 0.2
    assert [e[2] for e in node.report.events][-1] == "timeout"
