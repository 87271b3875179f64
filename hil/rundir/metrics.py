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

``honest_metrics`` adds what the figures above hide (``hil.config.scenario.MetricsParams``
holds its windows, bands and bounds):

- peak_force_after_startup_n, peak_command_after_startup_n: as the peaks above over
  t >= metrics.startup_s (the overall peak of a run that starts with sigma(0) = -2 always
  reads the drive's limit);
- chattering_after_startup_n_per_s: the total variation per second over t >= startup_s;
- command_beyond_limit_share, ..._after_startup_share: the share of cycles whose command
  |u| exceeds drive.force_limit_n (the drive clips them: the law is not the one running);
- settling_time_position_s, settling_time_sway_s: the first t from which |x - x_ref| (|phi|)
  stays within metrics.position_band_m (sway_band_rad) to the end; NaN if it never does;
- diverged (replacing the fixed bounds above), diverged_at_s: |x - x_ref| beyond
  metrics.diverged_error_m or |phi| beyond metrics.diverged_sway_rad, and the first t it was
  (NaN if never);
- all_finite (replacing the one above): no column of the signals is infinite or NaN, and
  every value the nodes recorded is finite when the caller says so; NaN in the columns of
  ``NAN_WHEN_NOT_STEPPED`` is left out: it marks a cycle in which the law was not stepped (no
  sample came, hil.control.node), not a value gone wrong.

``law_diagnostics``: of the controller's table (the law's internals and adaptive parameters),
what shows whether the adaptive part acts: the share of samples of theta_f and theta_g (every
rule, every cycle) at a projection bound, and the RMS of the three terms of the command
u = w - (mu / g_) sigma - K sign(sigma) (eq. 22): w_rms_n, sigma_term_rms_n, switching_rms_n.

``longest_gaps``: of a node's per-cycle wall clock, the longest intervals between cycles (a
stall of the process, or of the machine: ``hil.runs.machine`` tells which).
"""

from __future__ import annotations

import math

import numpy as np

from hil.config.scenario import MetricsParams
from hil.rundir.schema import Table


# NaN there: the controller did not step the law in that cycle (it held its command).
NAN_WHEN_NOT_STEPPED = ("sigma",)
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


def honest_metrics(signals: Table, period_s: float, params: MetricsParams,
                   force_limit_n: float, all_finite: bool = True) -> dict[str, float | bool]:
    """The figures of ``honest_metrics`` above, of a table with the columns of ``SIGNALS``."""
    t, x, phi, x_ref, cmd, applied = (
        signals[c] for c in ("t", "x", "phi", "x_ref", "force_cmd", "force_applied"))
    err = x - x_ref
    after = t >= params.startup_s - 1e-12
    values = signals.array  # column by column: no copy of a whole run (an hour: 350 MB)
    always = [i for i, c in enumerate(signals.columns) if c not in NAN_WHEN_NOT_STEPPED]
    finite = bool(all_finite
                  and not any(np.isinf(values[:, i]).any() for i in range(values.shape[1]))
                  and all(np.isfinite(values[:, i]).all() for i in always))
    with np.errstate(invalid="ignore"):
        beyond = np.abs(cmd) > force_limit_n
        lost = ((np.abs(err) > params.diverged_error_m)
                | (np.abs(phi) > params.diverged_sway_rad) | ~np.isfinite(err + phi))
    n_after = int(np.count_nonzero(after))
    return {
        "peak_force_after_startup_n": _max_abs(applied[after]),
        "peak_command_after_startup_n": _max_abs(cmd[after]),
        "chattering_after_startup_n_per_s": (
            float(np.sum(np.abs(np.diff(cmd[after]))) / (n_after * period_s))
            if n_after > 1 else math.nan),
        "command_beyond_limit_share": float(np.mean(beyond)) if len(t) else math.nan,
        "command_beyond_limit_after_startup_share": (
            float(np.mean(beyond[after])) if n_after else math.nan),
        "settling_time_position_s": _settling_time(t, err, params.position_band_m),
        "settling_time_sway_s": _settling_time(t, phi, params.sway_band_rad),
        "diverged": bool(lost.any() or not finite),
        "diverged_at_s": float(t[np.argmax(lost)]) if lost.any() else math.nan,
        "all_finite": finite,
    }


def law_diagnostics(controller: Table, adaptive_bounds: dict[str, tuple[float, float]],
                    sigma_gain: float) -> dict[str, float]:
    """The figures of ``law_diagnostics`` above. ``adaptive_bounds``: {prefix: (min, max)} of
    the adaptive parameters (``theta_f`` -> its projection bounds; none for the SMC);
    ``sigma_gain``: mu / g_ of eq. (22)."""
    out = {}
    for prefix in ("theta_f", "theta_g"):
        columns = [c for c in controller.columns if c.startswith(prefix + "_")]
        if prefix not in adaptive_bounds or not columns:
            out[f"{prefix}_at_bound_share"] = math.nan
            continue
        lo, hi = adaptive_bounds[prefix]
        values = np.stack([controller[c] for c in columns])
        out[f"{prefix}_at_bound_share"] = float(np.mean((values <= lo) | (values >= hi)))

    def rms(v: np.ndarray) -> float:
        v = v[np.isfinite(v)]
        return float(np.sqrt(np.mean(v ** 2))) if len(v) else math.nan

    out["w_rms_n"] = rms(controller["w"])
    out["sigma_term_rms_n"] = rms(sigma_gain * controller["sigma"])
    out["switching_rms_n"] = rms(controller["switching"])
    return out


def _settling_time(t: np.ndarray, values: np.ndarray, band: float) -> float:
    """The first t from which |values| <= band to the last sample (NaN: never, or no data)."""
    with np.errstate(invalid="ignore"):
        outside = ~(np.abs(values) <= band)
    if not len(t) or outside[-1]:
        return math.nan
    if not outside.any():
        return float(t[0])
    return float(t[np.flatnonzero(outside)[-1] + 1])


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
