"""The parts of ``crane-hil bench``'s real-time rows that need no run: the pairing of floor
and loop segments on fake numbers, the merged figures, the round-trip model, the tables'
shape, the targets, ``--only``, and the CPU hogs (started at nice 19, killed whatever ends
the block or the bench). No timing is asserted."""

import contextlib
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil.bench.hogs import NICE, cpu_hogs, niceness
from hil.bench.pairs import merge_counts, merge_quality, paired
from hil.bench.suite import RUNNABLE, _only
from hil.bench.tables import print_realtime, print_targets
from hil.bench.targets import not_fresh_pct, row_name, targets
from hil.bench.wire import rtt_model_us
from hil.errors import CraneHilError

ROOT = Path(__file__).resolve().parents[1]


def late(p99: float, scale: float = 1.0) -> dict:
    return {"p50": p99 / 2 * scale, "p99": p99, "p99.9": 2 * p99, "max": 4 * p99, "n": 100}


def test_each_pair_is_its_loop_over_the_floor_just_before_and_the_row_the_median():
    floors = [late(2.0), late(12.0), late(2.0), late(11.0), late(2.5), late(2.0)]
    loops = [late(3.0), late(13.2), late(2.0), late(22.0), late(2.5), late(40.0)]
    p = paired(loops, floors)
    assert [round(x["p99"], 9) for x in p["pairs"]] == [1.5, 1.1, 1.0, 2.0, 1.0, 20.0]
    assert p["median"]["p99"] == pytest.approx(1.3)  # (1.1 + 1.5) / 2: an even count
    assert p["median"]["max"] == pytest.approx(1.3)
    odd = paired(loops[:5], floors[:5])
    assert odd["median"]["p99"] == pytest.approx(1.1)


def test_a_floor_that_measured_nothing_is_no_vote():
    p = paired([late(3.0), late(4.0), late(5.0)], [late(1.0), {"p99": 0.0}, {}])
    assert math.isnan(p["pairs"][1]["p99"]) and math.isnan(p["pairs"][2]["p99"])
    assert p["median"]["p99"] == 3.0
    assert math.isnan(paired([late(1.0)], [{}])["median"]["p99"])
    with pytest.raises(ValueError):
        paired([late(1.0)], [])


def quality(ticks: int, stale: int, rt: float) -> dict:
    return {"ticks": ticks, "cycles_fresh": ticks - stale, "cycles_stale_or_missing": stale,
            "cycles_skipped": 0, "tpdos_expected": 2 * ticks, "tpdos_missing": stale,
            "tpdos_late": 1, "tpdos_stale": 1, "deadline_misses_at_drive": 0,
            "lockstep_reference": {"source": "MIL run", "control": {"rms_error_m": 2.0}},
            "control_effect": {"rms_error_m": {"realtime": rt, "lockstep": 2.0,
                                               "ratio": rt / 2.0}}}


def test_the_ticks_of_the_segments_add_up_and_the_control_effect_is_their_median():
    q = merge_quality([quality(5000, 5, 2.0), quality(5000, 0, 2.2), quality(4000, 10, 1.8)])
    assert q["ticks"] == 14000 and q["cycles_stale_or_missing"] == 15
    assert q["cycles_stale_or_missing_pct"] == pytest.approx(100 * 15 / 14000)
    assert q["cycles_fresh_pct"] + q["cycles_stale_or_missing_pct"] == pytest.approx(100.0)
    assert q["tpdos_late"] == 3 and q["tpdos_expected"] == 28000
    assert q["control_effect"]["rms_error_m"] == {"realtime": 2.0, "lockstep": 2.0,
                                                  "ratio": 1.0}
    assert merge_quality([{}, {}]) == {}


def segment(outcome="completed", reason="", coverage=1.0, trips=0) -> dict:
    return {"outcome": outcome, "reason": reason, "coverage": coverage, "cycles": 5000,
            "skipped_ticks": 1, "watchdog_trips": trips, "drive_faults": trips,
            "recoveries": trips, "downtime_cycles": 3 * trips, "steal_pct": 0.1}


def test_a_row_completes_only_when_every_segment_did():
    ok = merge_counts([segment(), segment()])
    assert ok["outcome"] == "completed" and ok["reason"] == "" and ok["coverage"] == 1.0
    assert ok["cycles"] == 10000 and ok["skipped_ticks"] == 2
    bad = merge_counts([segment(), segment("node_lost", "no TPDO for 1.0 s", 0.4, 1),
                        segment()])
    assert bad["outcome"] == "node_lost" and bad["coverage"] == 0.4
    assert bad["reason"] == "segment 2 of 3: no TPDO for 1.0 s"
    assert bad["watchdog_trips"] == 1 and bad["downtime_cycles"] == 3
    worst = merge_counts([segment("recovered", "1 fault, 1 recovered"),
                          segment("drive_fault", "EMCY 0x8700"), segment("node_lost", "x")])
    assert worst["outcome"] == "drive_fault" and worst["reason"].startswith("segment 2 of 3")
    assert merge_counts([segment(), segment("recovered", "r")])["outcome"] == "recovered"


def test_the_round_trip_model_counts_an_overlap_once():
    frames = {"sync": 50.0, "drive_tpdo": 120.0, "encoder_tpdo": 90.0, "wire": 260.0}
    plain = {"drive_response": 100.0, "tpdo_gap": 10.0}  # wake-up 60 + work 40
    timed = {"drive_response": 40.0, "tpdo_gap": 120.0}
    m = rtt_model_us(frames, plain, timed, unemulated_rtt_us=150.0)  # controller side 40
    assert m["parts_us"]["drive_wakeup"] == 60.0 and m["parts_us"]["controller_side"] == 40.0
    assert m["steps_us"] == {"sync": 60.0, "drive_work": 40.0, "tpdos": 210.0}
    assert m["rtt_us"] == 310.0  # not 260 + 150: the wake-ups ran beside the frames
    slow = rtt_model_us(frames, plain, timed, unemulated_rtt_us=310.0)  # controller 200
    assert slow["steps_us"]["tpdos"] == 210.0 and slow["rtt_us"] == 310.0
    slower = rtt_model_us(frames, plain, timed, unemulated_rtt_us=350.0)
    assert slower["steps_us"]["tpdos"] == 250.0  # a wake-up longer than the frames shows


def floor(p99: float) -> dict:
    return {"scheduling": "SCHED_FIFO 70", "lateness_us": late(p99), "skipped_ticks": 0}


def fake_row(pairs: int, hogs: bool = False, stale: int = 5) -> dict:
    segs = []
    for k in range(max(pairs, 1)):
        s = {"outcome": "completed", "sync_lateness_us": late(3.0 + k)}
        if pairs:
            s["floor"] = {"controller": floor(2.0), "drive": floor(2.0)}
            s["ratio_to_floor"] = {"p99": (3.0 + k) / 2.0}
        segs.append(s)
    q = quality(1000 * max(pairs, 1), stale, 2.0)
    for k in ("cycles_fresh", "cycles_stale_or_missing", "cycles_skipped"):
        q[f"{k}_pct"] = 100.0 * q[k] / q["ticks"]
    row = {"bus": "udp_multicast", "rate_hz": 1000, "sim_s": 1.0 * max(pairs, 1),
           "pairs": pairs, "segment_s": 1.0, "outcome": "completed", "reason": "",
           "coverage": 1.0, "scheduling": {"controller": "SCHED_FIFO 70"}, "quality": q,
           "sync_lateness_us": late(4.0), "rtt_us": late(200.0), "watchdog_trips": 0,
           "skipped_ticks": 0, "downtime_cycles": 0, "steal_pct": 0.1, "segments": segs}
    if pairs:
        row["lateness_ratio_to_floor"] = {"p50": 1.0, "p99": 2.5, "p99.9": 1.0, "max": 1.0}
        row["floor"] = {"controller": floor(2.0), "drive": floor(2.0)}
        row["floor_skipped_ticks"] = 0
    if hogs:
        row["hogs"] = [{"nice": 19, "cpu_s": 0.9}, {"nice": 19, "cpu_s": 0.8}]
        row["watchdog_trips_own"] = 0
    return row


def test_the_paired_row_prints_each_pair_and_the_median(capsys):
    print_realtime({"rows": [fake_row(3), fake_row(0, hogs=True)]})
    out = capsys.readouterr().out.splitlines()
    pairs = [line for line in out if line.strip().startswith("pair ")]
    assert len(pairs) == 3 and "1.50x" in pairs[0] and "2.50x" in pairs[2]
    assert any("median of the pairs: 2.50x" in line for line in out)
    assert any("2 CPU hogs at nice 19/19 (they got 1.7 CPU s)" in line for line in out)


def test_the_targets_of_the_real_time_rows():
    rows = [fake_row(3), fake_row(0, hogs=True, stale=20)]
    rows[1]["sim_s"], rows[1]["watchdog_trips"], rows[1]["watchdog_trips_own"] = 1.0, 1, 1
    got = {t["target"]: t for t in targets({"realtime": {"rows": rows}})}
    assert [row_name(r) for r in rows] == ["1 kHz", "1 kHz, 2 CPU hogs"]
    late_target = got["1 kHz SYNC lateness"]
    assert late_target["value"] == 2.5 and late_target["holds"] is False
    assert "median of 3 paired" in late_target["figure"]
    assert got["1 kHz stale or missing"]["value"] == pytest.approx(100 * 5 / 3000)
    hog = got["1 kHz, 2 CPU hogs stale or missing"]
    assert hog["value"] == pytest.approx(2.0) and hog["limit"] == "<= 0.5 %"
    assert hog["holds"] is False and got["1 kHz, 2 CPU hogs watchdog"]["holds"] is False
    assert not_fresh_pct({**rows[1], "coverage": 0.5}) is None
    assert "MIL cost" not in got  # a section that did not run judges nothing
    # a trip the host caused (hil.bench.trips) is shown, not judged
    rows[1]["watchdog_trips_own"] = 0
    hog_watchdog = {t["target"]: t for t in targets({"realtime": {"rows": rows}})}[
        "1 kHz, 2 CPU hogs watchdog"]
    assert hog_watchdog["value"] == "0 (of 1)" and hog_watchdog["holds"] is True


def test_the_targets_table_holds_the_long_names(capsys):
    print_targets(targets({"realtime": {"rows": [fake_row(0, hogs=True)]}}))
    lines = capsys.readouterr().out.splitlines()
    head = next(line for line in lines if line.startswith("target"))
    col = head.index("holds")
    rows = [line for line in lines if line.startswith("1 kHz, 2 CPU hogs")]
    assert len(rows) == 2 and all(line[col:].strip() in ("yes", "NO") for line in rows)


def test_only_names_parts_of_the_suite():
    assert _only(None) == set(RUNNABLE)
    assert _only(("hogs", "wire")) == {"hogs", "wire"}
    with pytest.raises(CraneHilError, match="not hog"):
        _only(("hog",))
    done = subprocess.run([sys.executable, "-m", "hil.cli", "bench", "--only", "nothing"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode != 0 and "--only takes" in done.stderr
    assert "Traceback" not in done.stderr


def gone(pid: int, timeout_s: float = 10.0) -> bool:
    end = time.monotonic() + timeout_s
    while True:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            return True
        if state == "Z":  # dead, its new parent not reaping it yet
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.02)


def test_the_hogs_run_at_nice_19_and_are_killed_when_the_block_raises():
    pids = []
    with pytest.raises(KeyError):
        with cpu_hogs(2) as procs:
            pids = [p.pid for p in procs]
            assert [niceness(pid) for pid in pids] == [NICE, NICE]
            raise KeyError("a run that failed")
    assert len(pids) == 2 and all(gone(pid) for pid in pids)
    assert all(p.returncode is not None for p in procs)


def test_the_hogs_die_with_a_bench_killed_outright(tmp_path):
    script = ("import sys, time\nfrom hil.bench.hogs import cpu_hogs\n"
              "with cpu_hogs(2) as procs:\n"
              "    print(' '.join(str(p.pid) for p in procs), flush=True)\n"
              "    time.sleep(60)\n")
    bench = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, stdout=subprocess.PIPE,
                             text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    pids = []
    try:
        pids = [int(x) for x in bench.stdout.readline().split()]
        assert len(pids) == 2
        bench.send_signal(signal.SIGKILL)  # no finally runs: the kernel kills the hogs
        bench.wait(timeout=10)
        assert all(gone(pid) for pid in pids)
    finally:
        bench.kill()
        bench.wait()
        for pid in pids:  # the test failed: no hog left to the other tests
            with contextlib.suppress(OSError):
                if b"hil.bench.hogs" in Path(f"/proc/{pid}/cmdline").read_bytes():
                    os.kill(pid, signal.SIGKILL)


def test_the_lockstep_rate_is_not_met_by_a_run_that_ended_early():
    def section(outcome):
        rows = [{"bus": "udp_multicast", "recording": rec, "outcome": o, "equals_mil": True}
                for rec, o in ((True, "completed"), (False, outcome))]
        return {"lockstep": {"rows": rows, "udp_cycles_per_s": 6000.0}}
    fine = {t["target"]: t for t in targets(section("completed"))}["lockstep over UDP"]
    lost = {t["target"]: t for t in targets(section("node_lost"))}["lockstep over UDP"]
    assert fine["holds"] is True and lost["holds"] is False and lost["value"] == 6000.0
