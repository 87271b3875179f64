"""``crane-hil bench hil --against REV``: how two commits' figures are compared (the runs
themselves take minutes: docs/benchmarks.md has a full comparison)."""

import pytest

from hil.bench.against import compare, holds
from hil.cli import main


def rows(late, rtt, misses=0, cps=2500.0):
    rt = {"bus": "udp_multicast", "mode": "realtime", "recording": True,
          "deadline_misses": misses, "sync_lateness_p99_us": late, "rtt_p50_us": rtt / 2,
          "rtt_p99_us": rtt, "stale_frames": 3, "loop_cycles_per_s": 1000.0}
    ls = {"bus": "udp_multicast", "mode": "lockstep", "recording": True,
          "loop_cycles_per_s": cps}
    return [rt, ls]


def test_a_figure_holds_within_ten_percent_or_better():
    assert holds(109.0, 100.0, "lower") and holds(50.0, 100.0, "lower")
    assert not holds(111.0, 100.0, "lower")
    assert holds(91.0, 100.0, "higher") and not holds(89.0, 100.0, "higher")
    assert holds(0, 0, "lower")  # no misses against none
    assert not holds(1, 0, "lower")


def test_medians_of_the_rounds_are_compared():
    current = [rows(2.0, 250.0), rows(30.0, 260.0), rows(2.1, 240.0)]  # one noisy round
    previous = [rows(2.0, 240.0), rows(2.2, 245.0), rows(2.4, 250.0)]
    by = {(f["row"], f["figure"]): f for f in compare(current, previous)}
    late = by["udp_multicast realtime recorded", "SYNC lateness p99 [us]"]
    assert (late["current_median"], late["previous_median"]) == (2.1, 2.2) and late["holds"]
    rtt = by["udp_multicast realtime recorded", "RTT p99 [us]"]
    assert rtt["ratio"] == pytest.approx(250.0 / 245.0) and rtt["holds"]
    assert ("udp_multicast lockstep recorded", "cycles/s") in by
    assert ("udp_multicast realtime recorded", "cycles/s") not in by  # real time: fixed rate
    slower = compare([rows(2.0, 300.0)], [rows(2.0, 250.0)])
    assert [f["figure"] for f in slower if not f["holds"]] == ["RTT p50 [us]", "RTT p99 [us]"]


def test_against_is_for_the_hil_benchmark_and_a_known_commit(capsys):
    assert main(["bench", "mil", "--against", "HEAD"]) == 1
    assert "--against compares" in capsys.readouterr().err
    assert main(["bench", "hil", "--against", "no-such-commit-anywhere"]) == 1
    assert "no-such-commit-anywhere" in capsys.readouterr().err
