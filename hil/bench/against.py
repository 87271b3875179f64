"""``crane-hil bench hil --against REV``: the HIL benchmark of this checkout and of commit REV,
side by side on one machine in one run, with the ratio of each figure.

Timing figures of a shared machine drift between runs by more than the differences sought
between two commits: so the two run alternately, ``rounds`` times (A B, B A, A B, ...), and
each figure is compared as the median of its rounds. REV is checked out in a temporary git
worktree (its own FMU is built there) and run with this checkout's Python environment
(``PYTHONPATH``); so is this checkout (HEAD, with its tracked changes when it has any, as
``git stash create`` records them without touching the checkout), so that the two sides
differ in their code only: in three comparisons of a commit with itself, the side run from
the checkout read the not-recorded row's typical-second SYNC lateness higher than the side
run from a worktree in most rounds (docs/benchmarks.md). Both worktrees are removed at the
end. A figure holds when this checkout's is
at most ``TOLERANCE`` above REV's (for cycles per second: at most that much below); equal
figures hold (0 misses against 0).

A round whose run did not cover its scenario (it ended early: a watchdog trip on a stalled
machine, say) is left out of that row's medians, each side's separately, and listed under
the table with how it ended (read from the run's own ``summary.json``, which every commit
writes): its figures are those of a shorter run. A row with no covered round on one side has
no median there and does not hold.

The rounds of one commit scatter: the same commit's SYNC lateness p99 moved between about 2
and 20 us from one run to the next here, its stale TPDOs (a count of a few to a few tens)
between 0 and 190. So each figure also gets ``p_worse``: the one-sided Mann-Whitney U test's
p-value that this checkout's rounds are worse than the other's (small: the difference is
more than the scatter of the rounds; 0.05 or more: the rounds cannot tell the two apart).
The verdict (``holds``) stays the medians' 10 %; ``p_worse`` says what a verdict means.

SYNC lateness is judged as the typical second's p99 (``SYNC late p99 of 1 s``: the median,
over the run's 1 s windows, of each window's p99), read from the controller's table of each
run; the whole run's p99 is shown beside it, not judged. The reason is a beat on this host:
a timer loop alone (SCHED_FIFO, pinned, nothing else running) has, about once a minute per
CPU, 2-3 s in which most ticks come 5-30 us late (a periodic preemption drifting through
the spin's last microseconds), so a 60 s run's p99 is about 3 us without such a burst and
13-21 us with one (1,100-1,500 late ticks are more than 1 % of 60,000), whichever commit
runs. A change that makes the loop late in a typical second moves the median; deadline
misses, stale TPDOs and the round trip's p99 are judged as before. To keep each run's table,
the benchmark of either commit runs with its module's ``tempfile`` pointing at a directory
this comparison keeps until it has read it (``KEEP_RUNS``: the same code, unchanged, in
both trees).

A floor is measured too: this checkout's floor loop (``floor.py``: the nodes' timer,
priorities and CPUs, doing nothing else) runs ``FLOOR_S`` right before and right after each
``bench hil``, and ``SYNC lateness p99/floor`` divides a run's p99 by the mean of the two
floors' p99 (the controller's: the SYNC is its tick). It is shown, not judged: a floor
outside the run did not follow the machine's level during it (a floor p99 of 4 us beside a
run's 9, of 20 beside a run's 3, in one comparison), unlike the interleaved floor of the
real-time target (``pairs.py``), which the other commit's benchmark does not have.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from hil.bench.hil import covered, ended
from hil.errors import CraneHilError
from hil.paths import REPO_ROOT
from hil.rundir.files import read_node
from hil.rundir.metrics import percentiles

TOLERANCE = 0.10
FLOOR_S = 10.0  # each floor's length, before and after a bench run
# (row key, figure, better when: "lower" or "higher", judged: False for a figure only shown)
WINDOW_CYCLES = 1000  # one window of the typical second's lateness: 1 s at 1 kHz
FIGURES = (("deadline_misses", "misses", "lower", True),
           ("sync_lateness_p99_typical_us", "SYNC late p99 of 1 s [us]", "lower", True),
           ("sync_sent_p99_typical_us", "SYNC sent p99 of 1 s [us]", "lower", True),
           ("sync_lateness_p99_us", "SYNC lateness p99 [us]", "lower", False),
           ("sync_lateness_p99_per_floor", "SYNC lateness p99/floor", "lower", False),
           ("rtt_p50_us", "RTT p50 [us]", "lower", True),
           ("rtt_p99_us", "RTT p99 [us]", "lower", True),
           ("stale_frames", "stale TPDOs", "lower", True),
           ("loop_cycles_per_s", "cycles/s", "higher", True))


def _git(*args: str) -> str:
    try:
        done = subprocess.run(["git", "-C", str(REPO_ROOT), *args], check=True,
                              capture_output=True, text=True)
    except FileNotFoundError as exc:
        raise CraneHilError("--against needs git") from exc
    except subprocess.CalledProcessError as exc:
        raise CraneHilError(f"git {' '.join(args)}: {exc.stderr.strip()}") from exc
    return done.stdout.strip()


def _row_name(row: dict) -> str:
    return f"{row['bus']} {row['mode']} {'recorded' if row['recording'] else 'not recorded'}"


def _floor_p99_us(seconds: float) -> float:
    """The p99 lateness of the controller's floor loop, now (both nodes' loops at once)."""
    from hil.bench.floor import floors
    from hil.runs.processes import REALTIME

    return floors(1e-3, seconds, REALTIME)["controller"]["lateness_us"]["p99"]


def per_floor(rows: list[dict], floor_us: tuple[float, float]) -> list[dict]:
    """The real-time rows with their SYNC lateness p99 over the mean of the floors' p99
    around the run (``floor_us``: before, after), and those floors."""
    floor = sum(floor_us) / len(floor_us)
    for row in rows:
        if row["mode"] == "realtime":
            row["floor_p99_us"] = list(floor_us)
            row["sync_lateness_p99_per_floor"] = (row["sync_lateness_p99_us"] / floor
                                                  if floor > 0 else float("inf"))
    return rows


# ``crane-hil bench hil`` of a tree, its run directories kept in argv[2] (its module's
# ``tempfile.TemporaryDirectory`` gives that directory and removes nothing)
KEEP_RUNS = """
import contextlib, sys, types
from pathlib import Path
import hil.bench.hil as bench
keep = sys.argv[2]
bench.tempfile = types.SimpleNamespace(
    TemporaryDirectory=lambda *args, **kwargs: contextlib.nullcontext(keep))
bench.bench_hil(Path(sys.argv[1]))
"""


def typical_p99(values, window: int = WINDOW_CYCLES) -> float:
    """The median over ``values``' whole windows of ``window`` samples of each window's p99
    (finite values only; NaN when there is no whole window)."""
    v = np.asarray(values, dtype=float)
    p99 = [percentiles(v[i:i + window])["p99"] for i in range(0, len(v) - window + 1, window)]
    p99 = [p for p in p99 if np.isfinite(p)]
    return float(np.median(p99)) if p99 else float("nan")


def with_typical_lateness(rows: list[dict], runs: Path) -> list[dict]:
    """The real-time rows with ``sync_lateness_p99_typical_us`` and, where the controller
    records when its SYNC was handed to the bus (``sync_sent_us``, from 2026-12-24 on),
    ``sync_sent_p99_typical_us``, from the controller's table in each row's run directory
    under ``runs`` (named as ``bench hil`` names them)."""
    for row in rows:
        if row["mode"] == "realtime":
            run = runs / f"{row['bus']}-{row['mode']}-{row['recording']}"
            table = read_node(run, "controller", ("sync_lateness_us", "sync_sent_us")).table
            if table is None:
                raise CraneHilError(f"{run}: no controller table to read the lateness from")
            row["sync_lateness_p99_typical_us"] = typical_p99(table["sync_lateness_us"])
            if "sync_sent_us" in table.schema.columns:
                row["sync_sent_p99_typical_us"] = typical_p99(table["sync_sent_us"])
    return rows


def with_outcomes(rows: list[dict], runs: Path) -> list[dict]:
    """Every row with how its run ended (``outcome``, ``reason``, ``coverage``,
    ``expected_cycles``), from the ``summary.json`` of its run directory under ``runs``; a
    run with no summary ``failed``."""
    for row in rows:
        summary = runs / f"{row['bus']}-{row['mode']}-{row['recording']}" / "summary.json"
        try:
            run = json.loads(summary.read_text())["run"]
        except (OSError, ValueError, KeyError) as exc:
            run = {"outcome": "failed", "reason": f"no summary ({exc.__class__.__name__})",
                   "coverage": 0.0}
        row.update({k: run[k] for k in ("outcome", "reason", "coverage", "expected_cycles")
                    if k in run})
    return rows


def _bench_once(tree: Path, out: Path, floor_s: float = FLOOR_S) -> list[dict]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    before = _floor_p99_us(floor_s)
    keep = out.with_suffix(".runs")
    keep.mkdir()
    try:
        done = subprocess.run([sys.executable, "-c", KEEP_RUNS, str(out), str(keep)],
                              cwd=tree, env=env, capture_output=True, text=True)
        if done.returncode != 0 or not out.is_file():
            raise CraneHilError(f"`crane-hil bench hil` of {tree} failed (exit "
                                f"{done.returncode}): "
                                f"{(done.stderr or done.stdout).strip()[-800:]}")
        rows = with_outcomes(with_typical_lateness(json.loads(out.read_text())["rows"], keep),
                             keep)
    finally:
        shutil.rmtree(keep, ignore_errors=True)
    after = _floor_p99_us(floor_s)
    return per_floor(rows, (before, after))


def holds(current: float, previous: float, better: str) -> bool:
    """Whether ``current`` is within ``TOLERANCE`` of ``previous`` or better."""
    if current == previous:
        return True
    if better == "lower":
        return current <= previous * (1 + TOLERANCE)
    return current >= previous * (1 - TOLERANCE)


def compare(current: list[list[dict]], previous: list[list[dict]]) -> list[dict]:
    """Per row and figure: each covered round's values, their medians, the ratio and whether
    it holds (None: a figure shown, not judged), and the rounds left out (``left_out``: per
    side, the round numbers from 1 whose run did not cover its scenario). ``current``,
    ``previous``: the rows of each round."""
    out = []
    for i, row in enumerate(current[0]):
        realtime = row["mode"] == "realtime"
        kept = {side: [r[i] for r in rounds if covered(r[i])]
                for side, rounds in (("current", current), ("previous", previous))}
        left = {side: [n for n, r in enumerate(rounds, 1) if not covered(r[i])]
                for side, rounds in (("current", current), ("previous", previous))}
        for key, label, better, judged in FIGURES:
            if (key == "loop_cycles_per_s") == realtime or any(
                    key not in r[i] for r in (*current, *previous)):
                continue  # real time: timing figures; lockstep: speed; a figure of both
            a = [r[key] for r in kept["current"]]
            b = [r[key] for r in kept["previous"]]
            figure = {"row": _row_name(row), "figure": label, "current": a, "previous": b,
                      "left_out": left}
            if not (a and b):  # no covered round on a side: nothing to compare
                nan = float("nan")
                out.append({**figure, "current_median": nan, "previous_median": nan,
                            "ratio": nan, "holds": False if judged else None, "p_worse": nan})
                continue
            ma, mb = statistics.median(a), statistics.median(b)
            out.append({**figure, "current_median": ma, "previous_median": mb,
                        "ratio": ma / mb if mb else (1.0 if ma == mb else float("inf")),
                        "holds": holds(ma, mb, better) if judged else None,
                        "p_worse": p_worse(a, b, better)})
    return out


def left_out(results: dict[str, list[list[dict]]]) -> list[dict]:
    """The rounds whose run did not cover its scenario: side, round (from 1), row and how
    it ended."""
    return [{"side": side, "round": n, "row": _row_name(row), "ended": ended(row)}
            for side, rounds in results.items() for n, r in enumerate(rounds, 1)
            for row in r if not covered(row)]


def p_worse(current: list[float], previous: list[float], better: str) -> float:
    """The one-sided Mann-Whitney U test's p-value that ``current``'s rounds are worse than
    ``previous``'s (greater for a figure better when lower); 1.0 when the rounds are all
    equal."""
    from scipy.stats import mannwhitneyu

    if len(set(current) | set(previous)) <= 1:
        return 1.0
    alternative = "greater" if better == "lower" else "less"
    return float(mannwhitneyu(current, previous, alternative=alternative).pvalue)


def _this_commit(head: str, dirty: bool) -> str:
    """The commit this checkout's side runs: HEAD, or, with tracked changes, a commit of
    them (``git stash create``: the checkout, the index and the stash list are left as they
    are; an identity is given, since a fresh machine may have none)."""
    if not dirty:
        return head
    return _git("-c", "user.name=crane-hil", "-c", "user.email=crane-hil@invalid",
                "stash", "create") or head


def bench_against(rev: str, out: Path, rounds: int = 3) -> dict:
    if rounds < 1:
        raise CraneHilError("--rounds must be at least 1")
    sha = _git("rev-parse", "--verify", f"{rev}^{{commit}}")
    head = _git("rev-parse", "HEAD")
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    results: dict[str, list[list[dict]]] = {"current": [], "previous": []}
    with tempfile.TemporaryDirectory(prefix="crane-hil-against-") as tmp:
        trees = {"current": Path(tmp) / "this", "previous": Path(tmp) / "tree"}
        made = []
        try:
            for which, commit in (("current", _this_commit(head, dirty)), ("previous", sha)):
                _git("worktree", "add", "--detach", str(trees[which]), commit)
                made.append(trees[which])
            for r in range(rounds):
                order = ("current", "previous") if r % 2 == 0 else ("previous", "current")
                for which in order:
                    print(f"round {r + 1}/{rounds}: {which} "
                          f"({head[:8] if which == 'current' else sha[:8]})", flush=True)
                    results[which].append(_bench_once(trees[which],
                                                      Path(tmp) / f"{which}-{r}.json"))
        finally:
            for tree in made:
                _git("worktree", "remove", "--force", str(tree))
    figures = compare(results["current"], results["previous"])
    result = {"benchmark": "hil_against", "current": head + (" (modified)" if dirty else ""),
              "previous": sha, "rounds": rounds, "tolerance": TOLERANCE, "figures": figures,
              "rows": results, "left_out": left_out(results),
              "holds": all(f["holds"] is not False for f in figures)}
    print_against(result)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return result


def print_against(result: dict) -> None:
    print(f"\n`crane-hil bench hil`: {result['current'][:8]} (this checkout) against "
          f"{result['previous'][:8]}, {result['rounds']} round(s) each, alternating; medians")
    print(f"{'row':<34} {'figure':<26} {'this':>9} {'against':>9} {'ratio':>6} "
          f"{'p worse':>8}  holds")
    for f in result["figures"]:
        verdict = "(figure)" if f["holds"] is None else "yes" if f["holds"] else "NO"
        digits = 2 if f["figure"].endswith("/floor") else 1
        print(f"{f['row']:<34} {f['figure']:<26} {f['current_median']:>9.{digits}f} "
              f"{f['previous_median']:>9.{digits}f} {f['ratio']:>6.2f} {f['p_worse']:>8.3f}  "
              f"{verdict}")
    for gone in result.get("left_out", []):
        print(f"left out: {gone['side']} round {gone['round']}, {gone['row']}: {gone['ended']}")
    print("within 10 % of the other commit (or better): "
          + ("every figure" if result["holds"] else "NOT every figure")
          + "; p worse: the rounds' one-sided Mann-Whitney p-value that this checkout is worse "
            "(under 0.05: beyond the scatter of the rounds)")
