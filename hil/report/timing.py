"""The timing figure of a HIL run: SYNC lateness, RTT and compute time of the controller,
the SYNC period seen by the drive, and a histogram of the SYNC lateness."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hil.report.run import Run
from hil.report.style import new_figure, no_data, panel_tag, save, style, title
from hil.rundir.metrics import percentiles

TIMING_COLUMNS = ("sync_lateness_us", "rtt_us", "compute_us")  # of the controller's table


def _percentile_text(v: np.ndarray, unit: str = "us") -> str:
    p = percentiles(v)
    if not p["n"]:
        return "no data"
    return f"p50 {p['p50']:.4g}, p99 {p['p99']:.4g}, max {p['max']:.4g} {unit}"


def plot_timing(run: Run, path: Path) -> Path:
    """SYNC lateness, RTT and compute vs t; SYNC period at the drive; lateness histogram."""
    ctl = run.controller or {}
    drv = run.drive or {}
    fig = new_figure()
    (ax_late, ax_rtt), (ax_per, ax_hist) = fig.subplots(2, 2)
    fig.suptitle(f"{title(run)}  -  timing", fontsize=13, fontweight="bold")
    t_c = ctl.get("t", np.arange(len(ctl.get("seq", []))) * (run.period_s or 1e-3))
    late = ctl.get("sync_lateness_us")
    _lateness(ax_late, t_c, late)
    _round_trip(ax_rtt, t_c, ctl)
    _sync_period(ax_per, run, drv)
    _lateness_histogram(ax_hist, run, late)
    tmax = max([float(np.nanmax(a)) for a in (t_c, drv.get("t", np.array([])))
                if len(a) and np.isfinite(a).any()], default=0.0)
    if tmax > 0:
        for ax in (ax_late, ax_rtt, ax_per):
            ax.set_xlim(0.0, tmax + (run.period_s or 0.0))
    return save(fig, path)


def _lateness(ax, t_c: np.ndarray, late: np.ndarray | None) -> None:
    """(a) SYNC lateness at the controller: SYNC sent minus tick due, vs t."""
    if late is not None and np.isfinite(late).any():
        ax.plot(t_c, late, color="#1f77b4", lw=0.6,
                label=f"SYNC sent - tick due\n  ({_percentile_text(late)})")
        v = late[np.isfinite(late)]
        if v.max() - v.min() < 1e-9:  # lockstep: a flat line, give it some room
            ax.set_ylim(v.min() - 1.0, v.max() + 1.0)
        else:
            bottom, top = ax.get_ylim()
            ax.set_ylim(bottom, top + 0.35 * (top - bottom))  # room for the legend
        style(ax, "SYNC lateness [us]", legend=False)
        ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    else:
        no_data(ax, "SYNC lateness")
        style(ax, "SYNC lateness [us]")
    ax.set_xlabel("time t [s]")
    panel_tag(ax, "a", "SYNC lateness at the controller")


def _round_trip(ax, t_c: np.ndarray, ctl: dict) -> None:
    """(b) RTT and compute, log y (a few slow cycles would hide the others on a linear
    axis)."""
    drew = False
    for key, label, color in (("rtt_us", "RTT: SYNC sent -> both TPDOs in", "#ff7f0e"),
                              ("compute_us", "compute (control law)", "#9467bd")):
        v = ctl.get(key)
        if v is None:
            continue
        pos = np.where(np.isfinite(v) & (v > 0), v, np.nan)
        if np.isfinite(pos).any():
            ax.plot(t_c, pos, color=color, lw=0.5, alpha=0.85,
                    label=f"{label}\n  ({_percentile_text(v)})")
            drew = True
    if drew:
        ax.set_yscale("log")
        bottom, top = ax.get_ylim()
        ax.set_ylim(bottom, top * 30)  # room for the legend above the spikes
    else:
        no_data(ax, "RTT or compute time")
    style(ax, "time [us] (log)", legend=False)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    ax.set_xlabel("time t [s]")
    panel_tag(ax, "b", "Round trip and compute time")


def _sync_period(ax, run: Run, drv: dict) -> None:
    """(c) The SYNC period the drive saw, and where it ran on its own timer."""
    dt = drv.get("dt")
    if dt is not None and (dt > 0).any():
        t_d = drv.get("t", np.arange(len(dt)) * (run.period_s or 1e-3))
        own = drv.get("own_timer", np.zeros_like(dt))
        period_us = np.where(dt > 0, dt * 1e6, np.nan)
        sync = np.where(own == 0, period_us, np.nan)
        if run.period_s:
            ax.axhline(run.period_s * 1e6, color="0.2", ls="--", lw=0.9, zorder=1,
                       label=f"nominal {run.period_s * 1e6:.0f} us")
        ax.plot(t_d, sync, color="#2ca02c", lw=0.8, zorder=2,
                label=f"between SYNCs received\n  ({_percentile_text(sync)})")
        if (own != 0).any():
            ax.plot(t_d, np.where(own != 0, period_us, np.nan), color="0.5", lw=0.6,
                    zorder=2, label="drive on its own timer (no SYNC)")
        finite = period_us[np.isfinite(period_us)]
        if finite.max() - finite.min() < 1e-6:  # lockstep: a flat line, give it some room
            mid = float(finite.mean())
            ax.set_ylim(mid * 0.9, mid * 1.1)
        else:
            bottom, top = ax.get_ylim()
            ax.set_ylim(bottom, top + 0.35 * (top - bottom))
        style(ax, "SYNC period [us]", legend=False)
        ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    else:
        no_data(ax, "SYNC period at the drive")
        style(ax, "SYNC period [us]")
    ax.set_xlabel("time t [s]")
    panel_tag(ax, "c", "SYNC period at the drive")


def _lateness_histogram(ax, run: Run, late: np.ndarray | None) -> None:
    """(d) Histogram of the SYNC lateness (log counts)."""
    if late is not None and np.isfinite(late).any():
        v = late[np.isfinite(late)]
        lo, hi = float(v.min()), float(v.max())
        if hi - lo < 1e-9:
            bins = np.array([lo - 0.5, hi + 0.5])
        else:
            bins = np.linspace(lo, hi, 60)
        ax.hist(v, bins=bins, color="#1f77b4", edgecolor="white", linewidth=0.4)
        ax.set_yscale("log")
        ax.set_title(f"{len(v)} SYNCs", fontsize=9, loc="right")
        if run.mode == "lockstep":
            ax.text(0.5, 0.6, "lockstep: time is virtual, SYNCs are never late",
                    transform=ax.transAxes, ha="center", fontsize=9, color="0.3")
    else:
        no_data(ax, "SYNC lateness")
    ax.set_xlabel("SYNC lateness [us]")
    style(ax, "SYNC count (log)", legend=False)
    panel_tag(ax, "d", "SYNC lateness histogram")
