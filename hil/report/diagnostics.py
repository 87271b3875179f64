"""What the law did in one run, from the controller's table (issue 19, item 4): whether the
adaptive part acts at all. At the paper's parameters theta_g sits at its lower projection bound
and w stays near 1 N next to some 100 N of (mu/g_) sigma: the AFSMC then acts as a fixed
sliding-mode law, which no trajectory plot shows.

``<name>_diagnostics.png``:

(a) the share of the rules whose theta_f (theta_g) is at a projection bound (eq. 7), over time,
    and over the run in the legend (the sweep's ``theta_*_at_bound_share``); the AFSMC only;
(b) the terms of the command, eq. (22): u = w - (mu/g_) sigma - K sign(sigma), each as its RMS
    over a sliding window and over the run; the sigma term is u - w + switching, as the law
    summed it;
(c) the sigma phase portrait (sigma, sigma'), coloured by time, on symmetric log axes: the
    reaching phase and the sliding (chattering) about sigma = 0.

The bounds come from the summary's ``law`` section (written for AFSMC runs); a run without it
(the SMC, an older run) gets no panel (a).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hil.report.run import Run
from hil.report.style import C_APPLIED, C_CMD, C_PHI, C_X, new_figure, no_data, panel_tag, \
    save, style, title
from hil.rundir.schema import Table

DIAGNOSTIC_COLUMNS = ("sigma", "sigma_dot", "w", "switching", "force_cmd")
SIGMA_LINEAR, SIGMA_DOT_LINEAR = 1e-3, 1.0  # the linear parts of the portrait's symlog axes
RMS_WINDOW_S = 0.05  # a few periods of the switching term's limit cycle (~100 Hz)


def has_diagnostics(run: Run) -> bool:
    """A run whose controller table holds what the figure draws (MIL and HIL runs)."""
    c = run.controller
    return c is not None and len(c) > 0 and all(k in c for k in DIAGNOSTIC_COLUMNS)


def at_bound_share(controller: Table, prefix: str, bounds) -> np.ndarray | None:
    """Per row, the share of the ``prefix``_i columns at (or beyond) a bound; None if the table
    has no such column."""
    columns = [c for c in controller.columns if c.startswith(prefix + "_")]
    if not columns:
        return None
    lo, hi = bounds
    values = np.stack([controller[c] for c in columns])
    return np.mean((values <= lo) | (values >= hi), axis=0)


def command_terms(controller: Table) -> dict[str, np.ndarray]:
    """The terms of eq. (22) as they enter u: w, -(mu/g_) sigma, -switching."""
    w, sw, u = controller["w"], controller["switching"], controller["force_cmd"]
    return {"w": w, "-(mu/g_) sigma": u - w + sw, "-switching": -sw}


def _rms(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v ** 2))) if len(v) else float("nan")


def plot_diagnostics(run: Run, path: Path) -> Path:
    """(a) time at the bounds of theta, (b) the terms of the command, (c) sigma phase portrait."""
    c = run.controller
    fig = new_figure((10, 10))
    grid = fig.add_gridspec(3, 1, height_ratios=[0.8, 1.0, 1.3])
    fig.suptitle(title(run) + "  -  law diagnostics", fontsize=13, fontweight="bold")
    t = c["t"]
    _bounds_panel(fig.add_subplot(grid[0]), t, c, run.summary.get("law"))
    _terms_panel(fig.add_subplot(grid[1]), t, c, run.period_s)
    _phase_portrait(fig, fig.add_subplot(grid[2]), t, c)
    return save(fig, path)


def moving_rms(v: np.ndarray, n: int) -> np.ndarray:
    """The RMS over the last ``n`` samples (fewer at the start); NaN samples count as 0."""
    sq = np.cumsum(np.where(np.isfinite(v), v, 0.0) ** 2)
    k = np.arange(len(v))
    lo = np.maximum(k - n, -1)
    window = sq - np.where(lo >= 0, sq[np.maximum(lo, 0)], 0.0)
    return np.sqrt(window / np.minimum(k + 1, n))


def _terms_panel(ax, t: np.ndarray, c: Table, period_s: float | None) -> None:
    """Each term's RMS over a sliding window: the switching term flips sign every few cycles,
    so its raw trace would hide the others."""
    n = max(1, int(round(RMS_WINDOW_S / period_s))) if period_s else 1
    for (label, v), color in zip(command_terms(c).items(), (C_X, C_PHI, C_CMD)):
        ax.plot(t, moving_rms(v, n), color=color, lw=1.2,
                label=f"{label} (RMS over the run {_rms(v):.3g} N)")
    ax.set_yscale("log")
    panel_tag(ax, "b", f"Terms of the command, eq. (22): RMS over {RMS_WINDOW_S * 1e3:g} ms")
    style(ax, "force [N]")
    ax.set_xlabel("time t [s]")


def _bounds_panel(ax, t: np.ndarray, c: Table, law: dict | None) -> None:
    panel_tag(ax, "a", "Adaptive parameters at their projection bounds, eq. (7)")
    drawn = False
    for prefix, color in (("theta_f", C_X), ("theta_g", C_APPLIED)):
        bounds = (law or {}).get(f"{prefix}_bounds")
        share = at_bound_share(c, prefix, bounds) if bounds else None
        if share is None:
            continue
        ax.plot(t, 100 * share, color=color, lw=1.2, label=f"{prefix}: {100 * share.mean():.1f}"
                f" % of rule-samples at [{bounds[0]:g}, {bounds[1]:g}]")
        drawn = True
    if not drawn:
        no_data(ax, "adaptive parameter with bounds")
    ax.set_ylim(-5, 105)
    style(ax, "rules at a bound [%]", loc="center right")


def _phase_portrait(fig, ax, t: np.ndarray, c: Table) -> None:
    s, sd = c["sigma"], c["sigma_dot"]
    ok = np.isfinite(s) & np.isfinite(sd)
    points = ax.scatter(s[ok], sd[ok], c=t[ok], s=2, cmap="viridis", rasterized=True)
    if ok.any():
        first, last = np.flatnonzero(ok)[[0, -1]]
        ax.plot(s[first], sd[first], "o", color=C_PHI, label="start")
        ax.plot(s[last], sd[last], "s", color="black", label="end")
        fig.colorbar(points, ax=ax, label="time t [s]")
    ax.axvline(0.0, color="0.5", lw=0.8)
    # symmetric log axes: the reaching phase (sigma(0) = -2) and the sliding about 0 both show
    ax.set_xscale("symlog", linthresh=SIGMA_LINEAR)
    ax.set_yscale("symlog", linthresh=SIGMA_DOT_LINEAR)
    panel_tag(ax, "c", "Sliding variable: phase portrait")
    style(ax, "sigma' [sigma / s]", loc="upper right")
    ax.set_xlabel("sigma")
