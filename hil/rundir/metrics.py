"""Control metrics of a run, computed from its per-cycle signals.

- rms_error_m: RMS of x - x_ref over the whole run;
- final_error_m: |x - x_ref| at the last sample, at t = last_t_s (the scenario's end only if
  the data reach it: the table then says "final error", else "error at t = ...");
- max_abs_error_after_settle_m, max_abs_sway_after_settle_rad: over t >= settle_time_s (NaN,
  not measured, for a run that ended before, such as a node killed early);
- peak_force_n: max |force applied by the drive|; peak_command_n: max |force command|;
- chattering_n_per_s: total variation of the force command, sum |u[k] - u[k-1]|, per second;
- energy_j: mechanical work delivered by the drive, integral of |F_applied * x_dot| dt (a drive
  without regeneration spends energy on braking too);
- all_finite: every value the run computed (plant state, command, applied force) is finite;
  diverged: the trolley ended up more than DIVERGED_ERROR_M from its reference, or the rope
  beyond DIVERGED_SWAY_RAD (past horizontal): the loop is lost, whatever the other figures say.

``longest_gaps``: of a node's per-cycle wall clock, the longest intervals between cycles (a
stall of the process, or of the machine: ``hil.runs.machine`` tells which).
"""

from __future__ import annotations

import math

import numpy as np

from hil.rundir.schema import Table


DIVERGED_ERROR_M = 10.0
DIVERGED_SWAY_RAD = math.pi / 2


def control_metrics(signals: Table, period_s: float, settle_time_s: float,
                    all_finite: bool | None = None) -> dict[str, float]:
    """The metrics above, of a table with the columns of ``SIGNALS`` (the rows both sides of
    a HIL run recorded; ``all_finite``: of everything each side recorded, when given)."""
    t, x, phi, x_dot, x_ref, force_cmd, force_applied = (
        signals[c] for c in ("t", "x", "phi", "x_dot", "x_ref", "force_cmd", "force_applied"))
    err = x - x_ref
    settled = t >= settle_time_s - 1e-12
    duration = len(t) * period_s
    finite = all(bool(np.isfinite(v).all()) for v in (x, phi, x_dot, force_cmd, force_applied))
    if all_finite is not None:
        finite = finite and all_finite
    with np.errstate(invalid="ignore"):
        diverged = bool(np.any(np.abs(err) > DIVERGED_ERROR_M)
                        or np.any(np.abs(phi) > DIVERGED_SWAY_RAD) or not finite)
    return {
        "rms_error_m": float(np.sqrt(np.mean(err ** 2))),
        "final_error_m": float(abs(err[-1])),
        "max_abs_error_after_settle_m": _max_abs(err[settled]),
        "max_abs_sway_after_settle_rad": _max_abs(phi[settled]),
        "peak_force_n": float(np.max(np.abs(force_applied))),
        "peak_command_n": float(np.max(np.abs(force_cmd))),
        "chattering_n_per_s": float(np.sum(np.abs(np.diff(force_cmd))) / duration),
        "energy_j": float(np.sum(np.abs(force_applied * x_dot)) * period_s),
        "all_finite": finite,
        "diverged": diverged,
        "covered_s": duration,
        "last_t_s": float(t[-1]),
    }


def _max_abs(values: np.ndarray) -> float:
    return float(np.max(np.abs(values))) if len(values) else math.nan


def percentiles(values: np.ndarray, points: tuple[float, ...] = (50, 99)) -> dict[str, float]:
    """{"p50": ..., "p99": ..., "max": ..., "n": ...} of the finite values (NaN when none):
    the one percentile helper of the bench (summaries, figures, benchmarks)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    keys = [f"p{p:g}" for p in points]
    if len(v) == 0:
        return {**{k: math.nan for k in keys}, "max": math.nan, "n": 0}
    return {**{k: float(x) for k, x in zip(keys, np.percentile(v, points))},
            "max": float(v.max()), "n": int(len(v))}


def longest_gaps(wall: np.ndarray, top: int = 5) -> list[dict]:
    """The ``top`` longest intervals between consecutive cycles of a node, longest first.

    ``wall``: the node's ``wall`` column (its clock at each row: CLOCK_MONOTONIC seconds,
    the same clock in every process of the machine). Each gap is ``{"cycle": the row after
    which it opens, "t_s": that row's wall time since the first row, "wall_s": that wall
    time, "length_ms": the interval to the next row}``; rows with a non-finite wall time are
    left out (a gap then spans them).
    """
    wall = np.asarray(wall, dtype=float)
    rows = np.flatnonzero(np.isfinite(wall))
    if len(rows) < 2:
        return []
    w = wall[rows]
    length = np.diff(w)
    order = np.argsort(-length, kind="stable")[:top]  # equal gaps: the earlier first
    return [{"cycle": int(rows[i]), "t_s": float(w[i] - w[0]), "wall_s": float(w[i]),
             "length_ms": float(length[i] * 1e3)} for i in order]
