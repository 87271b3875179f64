"""``crane-hil bench hil --against REV``: how two commits' figures are compared (the runs
themselves take minutes: docs/benchmarks.md has a full comparison)."""

import pytest

from hil.bench.against import compare, holds, per_floor
from hil.cli import main


def rows(late, rtt, misses=0, cps=2500.0, floor=(1.0, 1.0)):
    rt = {"bus": "udp_multicast", "mode": "realtime", "recording": True,
          "deadline_misses": misses, "sync_lateness_p99_us": late, "rtt_p50_us": rtt / 2,
          "rtt_p99_us": rtt, "stale_frames": 3, "loop_cycles_per_s": 1000.0}
    ls = {"bus": "udp_multicast", "mode": "lockstep", "recording": True,
          "loop_cycles_per_s": cps}
    return per_floor([rt, ls], floor)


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
    assert [f["figure"] for f in slower if f["holds"] is False] == ["RTT p50 [us]", "RTT p99 [us]"]


def test_against_is_for_the_hil_benchmark_and_a_known_commit(capsys):
    assert main(["bench", "mil", "--against", "HEAD"]) == 1
    assert "--against compares" in capsys.readouterr().err
    assert main(["bench", "hil", "--against", "no-such-commit-anywhere"]) == 1
    assert "no-such-commit-anywhere" in capsys.readouterr().err


def test_the_floor_ratio_is_shown_and_p_worse_tells_a_difference_from_the_scatter():
    """The lateness per floor around each run is a figure with no verdict; the raw p99 is
    judged. ``p_worse`` is small only when every round of this checkout is worse than every
    round of the other (5 against 5: p = 0.004), not when one noisy round moved a median."""
    current = [rows(16.0, 250.0, floor=(7.0, 9.0)), rows(17.0, 250.0, floor=(8.5, 8.5))]
    previous = [rows(8.0, 250.0, floor=(4.0, 4.0)), rows(9.0, 250.0, floor=(4.5, 4.5))]
    by = {(f["row"], f["figure"]): f for f in compare(current, previous)}
    shown = by["udp_multicast realtime recorded", "SYNC lateness p99/floor"]
    assert shown["current"] == [2.0, 2.0] and shown["previous"] == [2.0, 2.0]
    assert shown["holds"] is None and shown["p_worse"] == 1.0
    judged = by["udp_multicast realtime recorded", "SYNC lateness p99 [us]"]
    assert judged["ratio"] == pytest.approx(16.5 / 8.5) and judged["holds"] is False
    assert rows(8.0, 250.0, floor=(3.0, 5.0))[0]["floor_p99_us"] == [3.0, 5.0]
    worse = compare([rows(v, 300.0) for v in (11.0, 12.0, 13.0, 14.0, 15.0)],
                    [rows(v, 250.0) for v in (5.0, 6.0, 7.0, 8.0, 9.0)])
    late = next(f for f in worse if f["figure"] == "SYNC lateness p99 [us]")
    assert not late["holds"] and late["p_worse"] == pytest.approx(1 / 252, rel=0.5)
    noisy = compare([rows(v, 250.0) for v in (2.0, 2.1, 30.0, 2.2, 2.0)],
                    [rows(v, 250.0) for v in (2.0, 2.2, 2.1, 1.9, 16.0)])
    late = next(f for f in noisy if f["figure"] == "SYNC lateness p99 [us]")
    assert late["p_worse"] > 0.2
    faster = compare([rows(2.0, 250.0, cps=c) for c in (4000.0, 4100.0, 4200.0)],
                     [rows(2.0, 250.0, cps=c) for c in (3000.0, 3100.0, 3200.0)])
    speed = next(f for f in faster if f["figure"] == "cycles/s")
    assert speed["holds"] and speed["p_worse"] > 0.9
