"""``crane-hil bench hil --against REV``: how two commits' figures are compared (the runs
themselves take minutes: docs/benchmarks.md has a full comparison)."""

import numpy as np
import pytest

from hil.bench.against import (compare, holds, per_floor, typical_p99,
                               with_typical_lateness)
from hil.cli import main
from hil.rundir.files import write_node
from hil.rundir.schema import CONTROLLER

TYPICAL = "SYNC late p99 of 1 s [us]"
WHOLE = "SYNC lateness p99 [us]"


def rows(late, rtt, misses=0, cps=2500.0, floor=(1.0, 1.0), typical=None):
    rt = {"bus": "udp_multicast", "mode": "realtime", "recording": True,
          "deadline_misses": misses, "sync_lateness_p99_us": late,
          "sync_lateness_p99_typical_us": late if typical is None else typical,
          "rtt_p50_us": rtt / 2, "rtt_p99_us": rtt, "stale_frames": 3,
          "loop_cycles_per_s": 1000.0}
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
    late = by["udp_multicast realtime recorded", TYPICAL]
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
    """The lateness per floor around each run is a figure with no verdict; the typical
    second's p99 is judged. ``p_worse`` is small only when every round of this checkout is worse than every
    round of the other (5 against 5: p = 0.004), not when one noisy round moved a median."""
    current = [rows(16.0, 250.0, floor=(7.0, 9.0)), rows(17.0, 250.0, floor=(8.5, 8.5))]
    previous = [rows(8.0, 250.0, floor=(4.0, 4.0)), rows(9.0, 250.0, floor=(4.5, 4.5))]
    by = {(f["row"], f["figure"]): f for f in compare(current, previous)}
    shown = by["udp_multicast realtime recorded", "SYNC lateness p99/floor"]
    assert shown["current"] == [2.0, 2.0] and shown["previous"] == [2.0, 2.0]
    assert shown["holds"] is None and shown["p_worse"] == 1.0
    judged = by["udp_multicast realtime recorded", TYPICAL]
    assert judged["ratio"] == pytest.approx(16.5 / 8.5) and judged["holds"] is False
    assert rows(8.0, 250.0, floor=(3.0, 5.0))[0]["floor_p99_us"] == [3.0, 5.0]
    worse = compare([rows(v, 300.0) for v in (11.0, 12.0, 13.0, 14.0, 15.0)],
                    [rows(v, 250.0) for v in (5.0, 6.0, 7.0, 8.0, 9.0)])
    late = next(f for f in worse if f["figure"] == TYPICAL)
    assert not late["holds"] and late["p_worse"] == pytest.approx(1 / 252, rel=0.5)
    noisy = compare([rows(v, 250.0) for v in (2.0, 2.1, 30.0, 2.2, 2.0)],
                    [rows(v, 250.0) for v in (2.0, 2.2, 2.1, 1.9, 16.0)])
    late = next(f for f in noisy if f["figure"] == TYPICAL)
    assert late["p_worse"] > 0.2
    faster = compare([rows(2.0, 250.0, cps=c) for c in (4000.0, 4100.0, 4200.0)],
                     [rows(2.0, 250.0, cps=c) for c in (3000.0, 3100.0, 3200.0)])
    speed = next(f for f in faster if f["figure"] == "cycles/s")
    assert speed["holds"] and speed["p_worse"] > 0.9


def test_a_burst_of_late_ticks_moves_the_whole_runs_p99_not_the_typical_seconds():
    """60 s at 1 kHz, 1 us late, with the host's beat (2 s of ticks 12 us late): the whole
    run's p99 is the burst's, the typical second's is not; a loop late by 2 us in every
    second moves both. Windows count whole seconds only; NaN rows (no tick) are left out."""
    quiet = np.full(60_000, 1.0)
    burst = quiet.copy()
    burst[30_000:32_000] = 12.0
    assert np.percentile(burst, 99) == 12.0 and typical_p99(burst) == 1.0
    assert typical_p99(quiet + 1.0) == 2.0
    tail = np.concatenate([quiet[:5_000], np.full(999, 50.0)])  # 5 whole windows and a part
    assert typical_p99(tail) == 1.0
    gaps = quiet[:3_000].copy()
    gaps[::7] = np.nan
    assert typical_p99(gaps) == 1.0 and np.isnan(typical_p99(quiet[:999]))


def test_the_typical_second_is_judged_and_the_whole_runs_p99_is_shown():
    bursts = compare([rows(v, 250.0, typical=2.0) for v in (13.0, 21.0, 15.0)],
                     [rows(v, 250.0, typical=2.0) for v in (2.8, 2.8, 13.2)])
    by = {f["figure"]: f for f in bursts if f["row"] == "udp_multicast realtime recorded"}
    assert by[WHOLE]["holds"] is None and by[WHOLE]["ratio"] > 4  # shown, with its p_worse
    assert by[TYPICAL]["holds"] is True
    later = compare([rows(3.0, 250.0, typical=t) for t in (2.4, 2.5, 2.6)],
                    [rows(3.0, 250.0, typical=t) for t in (2.0, 2.1, 2.2)])
    assert [f["figure"] for f in later if f["holds"] is False] == [TYPICAL]


def test_the_typical_lateness_is_read_from_each_real_time_runs_controller_table(tmp_path):
    """Run directories named as ``bench hil`` names them; a lockstep row gets no figure, and
    a real-time row without its table is an error, not a figure left out."""
    late = np.full(3_000, 1.5)
    late[1_000:2_000] = 40.0
    write_node(tmp_path / "udp_multicast-realtime-True", "controller",
               CONTROLLER.from_columns({"sync_lateness_us": late}, len(late)), [], {})
    rt, ls = rows(0.0, 250.0)
    del rt["sync_lateness_p99_typical_us"]
    with_typical_lateness([rt, ls], tmp_path)
    assert rt["sync_lateness_p99_typical_us"] == 1.5
    assert "sync_lateness_p99_typical_us" not in ls
    missing = dict(rt, recording=False)
    with pytest.raises(Exception, match="no controller table"):
        with_typical_lateness([missing], tmp_path)


SENT = "SYNC sent p99 of 1 s [us]"


def test_when_the_sync_was_handed_to_the_bus_is_judged_where_both_commits_record_it(tmp_path):
    """``sync_sent_us`` (a column from 2026-12-24 on) gives ``SYNC sent p99 of 1 s``; a
    commit before it has none, and the figure is then left out, not failed."""
    late, sent = np.full(2_000, 1.0), np.full(2_000, 6.0)
    write_node(tmp_path / "udp_multicast-realtime-True", "controller",
               CONTROLLER.from_columns({"sync_lateness_us": late, "sync_sent_us": sent},
                                       len(late)), [], {})
    rt, ls = rows(1.0, 250.0)
    with_typical_lateness([rt, ls], tmp_path)
    assert rt["sync_sent_p99_typical_us"] == 6.0 and "sync_sent_p99_typical_us" not in ls

    def with_sent(v):
        r = rows(1.0, 250.0)
        r[0]["sync_sent_p99_typical_us"] = v
        return r
    both = compare([with_sent(v) for v in (6.0, 7.0, 6.5)],
                   [with_sent(v) for v in (5.0, 5.2, 5.1)])
    assert [f["figure"] for f in both if f["holds"] is False] == [SENT]
    one = compare([with_sent(v) for v in (6.0, 7.0, 6.5)], [rows(1.0, 250.0)] * 3)
    assert SENT not in {f["figure"] for f in one}
    assert all(f["holds"] is not False for f in one)


def test_a_round_whose_run_ended_early_is_left_out_of_its_rows_medians_and_listed(capsys):
    """A watchdog trip ended one round's run after 857 of 60,000 cycles: its few-cycle figures
    are not a measurement of the row (its typical second is NaN, its counts are small)."""
    from hil.bench.against import left_out, print_against

    def short(r):
        r[0].update(outcome="drive_fault", reason="watchdog: no SYNC for 3.6 ms",
                    coverage=857 / 60_000, expected_cycles=60_000, cycles=857,
                    sync_lateness_p99_typical_us=float("nan"), stale_frames=0)
        return r

    current = [rows(2.0, 250.0), rows(2.2, 250.0), rows(2.4, 250.0)]
    previous = [rows(2.0, 240.0), short(rows(2.2, 250.0)), rows(2.3, 250.0)]
    by = {(f["row"], f["figure"]): f for f in compare(current, previous)}
    late = by["udp_multicast realtime recorded", TYPICAL]
    assert late["previous"] == [2.0, 2.3] and late["previous_median"] == pytest.approx(2.15)
    assert late["left_out"] == {"current": [], "previous": [2]} and late["holds"]
    speed = by["udp_multicast lockstep recorded", "cycles/s"]  # the other row keeps its rounds
    assert len(speed["previous"]) == 3 and speed["left_out"]["previous"] == []
    gone = left_out({"current": current, "previous": previous})
    assert gone == [{"side": "previous", "round": 2, "row": "udp_multicast realtime recorded",
                     "ended": "drive_fault: watchdog: no SYNC for 3.6 ms (857 of 60,000 "
                              "cycles)"}]
    none = compare([short(rows(2.0, 250.0))], [rows(2.0, 250.0)])
    judged = [f for f in none if f["row"] == "udp_multicast realtime recorded"
              and f["holds"] is not None]
    assert judged and all(f["holds"] is False and np.isnan(f["current_median"])
                          for f in judged)
    result = {"current": "a" * 40, "previous": "b" * 40, "rounds": 3, "figures": none,
              "left_out": gone, "holds": False}
    print_against(result)
    out = capsys.readouterr().out
    assert "left out: previous round 2, udp_multicast realtime recorded: drive_fault" in out
    assert "NOT every figure" in out


def test_how_each_run_ended_is_read_from_its_own_summary(tmp_path):
    """Every commit's run writes ``summary.json``: the outcome does not depend on what the
    other commit's benchmark put in its rows; a run without one failed."""
    import json

    from hil.bench.against import with_outcomes

    run = tmp_path / "udp_multicast-realtime-True"
    run.mkdir()
    (run / "summary.json").write_text(json.dumps({"run": {
        "outcome": "node_lost", "reason": "no TPDO for 1.0 s", "coverage": 0.5,
        "expected_cycles": 60_000, "cycles": 30_000}}))
    rt, ls = rows(2.0, 250.0)
    with_outcomes([rt, ls], tmp_path)
    assert (rt["outcome"], rt["reason"], rt["coverage"]) == ("node_lost", "no TPDO for 1.0 s",
                                                            0.5)
    assert ls["outcome"] == "failed" and ls["coverage"] == 0.0


def test_bench_hil_judges_no_target_on_a_run_that_ended_early_and_exits_1(tmp_path,
                                                                          monkeypatch):
    import hil.bench.hil as bench

    def row(**ended):
        return {"mode": "realtime", "deadline_miss_pct": 0.0, "sync_lateness_p99_us": 3.0,
                "loop_cycles_per_s": 1000.0, "outcome": "completed", "coverage": 1.0,
                **ended}
    fine = bench.judge([row(), row(mode="lockstep", loop_cycles_per_s=6000.0)])
    assert fine["runs_completed"] and all(fine["target_met"].values())
    short = bench.judge([row(outcome="drive_fault", coverage=0.014),
                         row(mode="lockstep", loop_cycles_per_s=6000.0)])
    assert not short["runs_completed"]
    assert not short["target_met"]["realtime_deadline_misses"]
    assert not short["target_met"]["realtime_sync_lateness_p99"]
    assert short["target_met"]["lockstep_cycles_per_s"]
    cut = bench.judge([row(), row(mode="lockstep", loop_cycles_per_s=6000.0, coverage=0.5)])
    assert not cut["runs_completed"] and not cut["target_met"]["lockstep_cycles_per_s"]
    words = bench.ended(row(outcome="drive_fault", reason="watchdog", cycles=857,
                            expected_cycles=60_000))
    assert words == "drive_fault: watchdog (857 of 60,000 cycles)"
    monkeypatch.setattr(bench, "bench_hil", lambda out: {"runs_completed": False})
    assert main(["bench", "hil", "--out", str(tmp_path / "hil.json")]) == 1
    monkeypatch.setattr(bench, "bench_hil", lambda out: {"runs_completed": True})
    assert main(["bench", "hil", "--out", str(tmp_path / "hil.json")]) == 0


def test_both_commits_run_from_a_worktree_of_their_own_holding_their_code(tmp_path,
                                                                          monkeypatch):
    """This checkout's side runs from a temporary worktree too (its tracked changes
    included), not from the checkout: the two sides differ in their code only."""
    import subprocess

    import hil.bench.against as against
    from hil.paths import REPO_ROOT

    seen = []

    def once(tree, out, floor_s=0.0):
        me = tree / "hil" / "bench" / "against.py"
        seen.append((tree, me.read_bytes() == (REPO_ROOT / me.relative_to(tree)).read_bytes()))
        return rows(2.0, 250.0)

    monkeypatch.setattr(against, "_bench_once", once)
    result = against.bench_against("HEAD", tmp_path / "against.json", rounds=2)
    trees = {tree for tree, _ in seen}
    assert len(seen) == 4 and len(trees) == 2 and REPO_ROOT not in trees
    assert all(same for tree, same in seen if tree.name == "this")  # this checkout's code
    assert result["holds"]
    listed = subprocess.run(["git", "-C", str(REPO_ROOT), "worktree", "list"],
                            capture_output=True, text=True, check=True).stdout
    assert not any(str(tree) in listed for tree in trees)  # both removed
