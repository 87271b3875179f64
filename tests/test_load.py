"""Bus load (hil/bus/load.py): bits per cycle from frames or a CAN log, loads per bitrate, and
the check ``crane-hil run`` makes before it starts."""

import subprocess
import sys
from pathlib import Path

import can
import pytest

from hil.bus.load import (BITRATES, WARN_LOAD, bits_of, bus_load, check_bitrate, cycle_bits,
                          dbc_cycle_frames, log_load, split_cycles)
from hil.bus.wire import frame_bits, frame_bits_max
from hil.errors import BusLoadError

ROOT = Path(__file__).resolve().parents[1]


def msg(ident, data=b""):
    return can.Message(arbitration_id=ident, data=data, is_extended_id=ident > 0x7FF)


def test_a_frame_costs_its_exact_bits_or_the_worst_case_of_its_dlc():
    data = bytes(range(8))
    assert bits_of((0x181, data)) == bits_of(msg(0x181, data)) == frame_bits(0x181, data)
    assert bits_of((0x181, 8)) == frame_bits_max(8) == 135
    assert bits_of((0x18FF50E5, 8)) == frame_bits_max(8, extended=True)  # 29-bit identifier
    assert bits_of((0x18FF50E5, data)) == frame_bits(0x18FF50E5, data, extended=True)


def test_the_dbc_cycle_is_sync_two_tpdos_and_the_rpdo():
    frames = dbc_cycle_frames()
    assert frames == [(0x080, 1), (0x181, 8), (0x182, 4), (0x201, 4)]
    # worst case 65 + 135 + 95 + 95 bits
    assert cycle_bits(frames) == 390


def test_cycles_run_from_one_sync_to_the_next():
    startup = [msg(0x201, bytes(7)), msg(0x181, bytes(8))]
    cycle = [msg(0x080, b"\x00"), msg(0x181, bytes(8)), msg(0x182, bytes(5)),
             msg(0x201, bytes(7))]
    longer = [msg(0x080, b"\x01"), msg(0x181, bytes(8)), msg(0x182, bytes(5)),
              msg(0x081, bytes(8)), msg(0x201, bytes(7))]
    stop = [msg(0x080, b"\x02"), msg(0x201, bytes(7))]
    cycles = split_cycles(startup + cycle + longer + stop)
    assert cycles == [cycle, longer]  # no start-up, and the last SYNC closes no cycle
    load = bus_load(cycles, 1e-3)
    a, b = cycle_bits(cycle), cycle_bits(longer)
    assert (load.cycles, load.bits_mean, load.bits_max) == (2, (a + b) / 2, b)
    assert load.load(1_000_000) == pytest.approx(b / 1000)
    assert load.mean_load(500_000) == pytest.approx((a + b) / 2 / 500)
    assert load.shortest_period_s(250_000) == pytest.approx(b / 250e3)
    assert [r["bitrate"] for r in load.rows()] == list(BITRATES)
    assert "1 Mbit/s" in load.table() and "125 kbit/s" in load.table()
    with pytest.raises(ValueError, match="no complete cycle"):
        bus_load(split_cycles(startup), 1e-3)


def test_the_load_of_a_blf_log(tmp_path):
    path = tmp_path / "frames.blf"
    frames = []
    for k in range(5):
        frames += [msg(0x080, bytes([k])), msg(0x181, bytes([k] * 8)),
                   msg(0x182, bytes([k] * 4)), msg(0x201, bytes([k] * 4))]
    for i, m in enumerate(frames):
        m.timestamp = 1.0 + i * 1e-4
    writer = can.BLFWriter(str(path))
    for m in frames:
        writer.on_message_received(m)
    writer.stop()
    load = log_load(path, 1e-3)
    expected = [cycle_bits(frames[i:i + 4]) for i in range(0, 16, 4)]  # 4 closed cycles
    assert load.cycles == 4 and load.bits_max == max(expected)
    assert load.bits_mean == pytest.approx(sum(expected) / 4)
    assert load.bits_max < cycle_bits(dbc_cycle_frames())  # real data beats the worst case


def test_check_bitrate_passes_warns_and_refuses():
    frames = dbc_cycle_frames()
    load, text = check_bitrate(frames, 1e-3, 1_000_000)
    assert load == pytest.approx(0.39) and "39 %" in text and "above" not in text
    load, text = check_bitrate(frames, 1e-3, 500_000)
    assert load == pytest.approx(0.78) and load > WARN_LOAD and "above 70 %" in text
    for bitrate in (250_000, 125_000):
        with pytest.raises(BusLoadError, match=r"cannot carry .* shortest cycle") as info:
            check_bitrate(frames, 1e-3, bitrate)
        assert "\n" not in str(info.value)
    assert check_bitrate(frames, 2e-3, 250_000)[0] == pytest.approx(0.78)


def test_crane_hil_run_refuses_a_bitrate_too_low_before_anything_runs(tmp_path):
    bus = tmp_path / "slow.yaml"
    bus.write_text("interface: virtual\nchannel: slow\nbitrate: 250000\n")
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run", "configs/paper_fig4.yaml",
                           "--out", str(out), "--bus", str(bus)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert errors == proc.stderr.splitlines()[-1:]  # one error line, and nothing after it
    assert errors[0].startswith("error: bus load 156 % at 250 kbit/s")
    assert not out.exists()
