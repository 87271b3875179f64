"""The bus logger (hil/bus/canlog.py): every frame it receives lands in the BLF file, in the
order of the timestamps, whatever order the socket handed them over in."""

import os
import random
import subprocess

import can
import pytest
from can.io import blf

from hil.bus.canlog import FrameLogger, read_log
from hil.errors import DiskSpaceError


class ScriptedBus:
    """Hands over ``batches`` of frames, one batch per blocking ``recv`` (then ``recv(0)``
    gives the rest of the batch); when they are done it sets the logger's stop, or raises
    ``fail``. ``wall`` moves to each batch's time as the batch is handed over."""

    def __init__(self, batches, wall, fail=None):
        self.batches = [list(b) for b in batches]
        self.current: list = []
        self.wall = wall
        self.fail = fail
        self.logger = None

    def recv(self, timeout):
        if timeout == 0.0:
            return self.current.pop(0) if self.current else None
        if not self.batches:
            if self.fail is not None:
                raise self.fail
            self.logger.stop.set()
            return None
        at, self.current = self.batches.pop(0)
        self.wall[0] = at
        return self.current.pop(0) if self.current else None  # (an empty batch: a timeout)


T0 = 1.8e9  # an epoch time (BLF keeps the start as a calendar date, the rest relative to it)


def frame(ident, t):
    """A frame stamped ``t`` s after T0."""
    return can.Message(arbitration_id=ident, data=bytes(8), is_extended_id=False,
                       timestamp=T0 + t)


def logged(tmp_path, batches, fail=None, hold_s=FrameLogger.HOLD_S):
    batches = [(T0 + at, b) for at, b in batches]
    total = sum(len(b) for _, b in batches)
    wall = [0.0]
    bus = ScriptedBus(batches, wall, fail)
    logger = FrameLogger(bus, tmp_path / "frames.blf", batch_s=0.0, hold_s=hold_s,
                         wall=lambda: wall[0])
    bus.logger = logger
    if fail is None:
        assert logger.run() == total
    else:
        with pytest.raises(type(fail)):
            logger.run()
    return [(f.arbitration_id, round(f.timestamp - T0, 6)) for f in read_log(logger.path)]


def test_frames_handed_over_out_of_order_are_written_in_timestamp_order(tmp_path):
    # the RPDO (sent on another CPU in answer to the encoder TPDO) reached the socket first,
    # and in the batch before it; the SYNC after it and a frame of the same timestamp keep
    # the order they came in
    batches = [(0.0001, [frame(0x080, 0.0), frame(0x181, 0.00005), frame(0x201, 0.0003)]),
               (0.0004, [frame(0x182, 0.0002), frame(0x080, 0.001), frame(0x701, 0.001)])]
    assert logged(tmp_path, batches) == [(0x080, 0.0), (0x181, 0.00005), (0x182, 0.0002),
                                         (0x201, 0.0003), (0x080, 0.001), (0x701, 0.001)]


def test_a_frame_later_than_the_hold_is_written_where_it_came(tmp_path):
    # held 0.5 s: written at the timeout 0.6 s later; a frame stamped before it that comes
    # after that can only follow it, and is not lost
    batches = [(0.05, [frame(0x181, 0.0), frame(0x080, 0.05)]), (0.6, []),
               (1.0, [frame(0x182, 0.02), frame(0x080, 0.9)])]
    assert logged(tmp_path, batches) == [(0x181, 0.0), (0x080, 0.05), (0x182, 0.02),
                                         (0x080, 0.9)]


def test_the_frames_held_are_written_when_the_bus_fails(tmp_path):
    batches = [(0.0, [frame(0x182, 0.0002), frame(0x181, 0.0001)])]
    got = logged(tmp_path, batches, fail=can.CanOperationError("bus gone"))
    assert got == [(0x181, 0.0001), (0x182, 0.0002)]


class QueuedBus(ScriptedBus):
    """As ``ScriptedBus``, but the rest of a batch comes by ``queued()``, as the UDP bus hands
    it over: a classical data frame as (timestamp, id, data), any other as its Message."""

    def queued(self):
        got, self.current = self.current[:3], self.current[3:]  # (a few a call)
        return [(m.timestamp, None, m) if m.is_extended_id or m.is_remote_frame
                else (m.timestamp, m.arbitration_id, bytes(m.data)) for m in got]


def test_frames_handed_over_without_a_message_make_the_file_python_can_writes(tmp_path):
    # the same frames, out of order across batches, through recv alone and through queued:
    # the two files are byte for byte the same (python-can's on_message_received for each)
    frames = [can.Message(arbitration_id=0x080 + i % 5, data=bytes(range(i % 9)),
                          is_extended_id=False, timestamp=T0 + i * 1e-4) for i in range(40)]
    frames[7] = can.Message(arbitration_id=0x1234, data=b"\1", is_extended_id=True,
                            timestamp=T0 + 7e-4)
    frames[9] = can.Message(arbitration_id=0x181, dlc=2, is_remote_frame=True,
                            is_extended_id=False, timestamp=T0 + 9e-4)
    order = frames[:10] + frames[15:25] + frames[10:15] + frames[25:]  # a late batch
    batches = [(T0 + 0.01 * (k + 1), order[k * 8:(k + 1) * 8]) for k in range(5)]
    files = []
    for kind in (ScriptedBus, QueuedBus):
        wall = [0.0]
        bus = kind([(at, [can.Message(**{f: getattr(m, f) for f in (
            "arbitration_id", "data", "is_extended_id", "is_remote_frame", "dlc",
            "timestamp")}) for m in b]) for at, b in batches], wall)
        path = tmp_path / f"{kind.__name__}.blf"
        logger = FrameLogger(bus, path, batch_s=0.0, wall=lambda w=wall: w[0])
        bus.logger = logger
        assert logger.run() == 40
        files.append(path.read_bytes())
    assert files[0] == files[1]
    got = read_log(tmp_path / "QueuedBus.blf")
    assert [(m.arbitration_id, round(m.timestamp - T0, 6)) for m in got] == [
        (m.arbitration_id, round(m.timestamp - T0, 6)) for m in frames]


@pytest.mark.skipif(os.geteuid() != 0, reason="mounting a tmpfs needs root")
def test_a_disk_that_fills_mid_container_leaves_a_log_that_reads_to_its_last_container(
        tmp_path):
    mnt = tmp_path / "disk"
    mnt.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], check=True)
    try:
        with open(mnt / "filler", "wb") as f:  # all but about 300 kB taken
            f.write(b"\0" * (1024 - 300) * 1024)
        # random data: zlib cannot shrink the containers, so one is cut by the disk
        rng = random.Random(1)
        batches = [(0.01 * k, [can.Message(arbitration_id=0x181, data=rng.randbytes(8),
                                           is_extended_id=False, timestamp=T0 + k * 1e-3 + i * 1e-6)
                               for i in range(400)]) for k in range(200)]
        with pytest.raises(DiskSpaceError, match="the disk filled"):
            logged(mnt, batches, hold_s=0.0)
        data = (mnt / "frames.blf").read_bytes()  # whole containers, to the last byte
        at = blf.FILE_HEADER_SIZE
        while at < len(data):
            signature, _, _, size, _ = blf.OBJ_HEADER_BASE_STRUCT.unpack_from(data, at)
            assert signature == b"LOBJ", at
            at += size + size % 4
        assert at == len(data) > blf.FILE_HEADER_SIZE
        frames = read_log(mnt / "frames.blf")
        assert 0 < len(frames) < 80_000
        assert [m.timestamp for m in frames] == sorted(m.timestamp for m in frames)
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=True)
