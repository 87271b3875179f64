"""Controllers compared on one scenario: overlaid error, sway and force, and a table."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from hil.report.run import Run
from hil.report.style import (CONTROLLER_COLORS, ENVELOPE_S, FALLBACK_COLORS, LOWPASS_HZ,
                              envelope, fmt, has_data, lowpass, new_figure, panel_tag,
                              sample_period, save, style)

# (label, summary key, display unit, scale from SI) of the comparison table.
COMPARISON_METRICS = (
    ("tracking RMS error", "rms_error_m", "mm", 1e3),
    ("max error after settle", "max_abs_error_after_settle_m", "mm", 1e3),
    ("max sway after settle", "max_abs_sway_after_settle_rad", "mrad", 1e3),
    ("peak force", "peak_force_n", "N", 1.0),
    ("chattering", "chattering_n_per_s", "N/s", 1.0),
    ("energy", "energy_j", "J", 1.0),
)




def _labels(runs: list[Run]) -> list[str]:
    kinds = [r.controller_kind for r in runs]
    return [k if kinds.count(k) == 1 else f"{k} ({r.name})" for k, r in zip(kinds, runs)]


def comparison_rows(runs: list[Run]) -> list[dict]:
    """One dict per run: label, run name and the metrics (SI, as in summary.json)."""
    rows = []
    for label, run in zip(_labels(runs), runs):
        control = run.summary.get("control", {})
        row = {"controller": label, "run": run.name, "mode": run.mode}
        for _, key, _, _ in COMPARISON_METRICS:
            v = control.get(key)
            row[key] = float(v) if isinstance(v, int | float) else math.nan
        rows.append(row)
    return rows


def comparison_table(scenario: str, runs: list[Run]) -> str:
    """A Markdown table: one row per controller, the columns of COMPARISON_METRICS."""
    head = ["controller", "run", "mode"] + [f"{label} [{unit}]"
                                            for label, _, unit, _ in COMPARISON_METRICS]
    lines = [f"## {scenario}: controllers compared", "",
             "| " + " | ".join(head) + " |",
             "| " + " | ".join(["---"] * 3 + ["---:"] * len(COMPARISON_METRICS)) + " |"]
    for row in comparison_rows(runs):
        cells = [row["controller"], row["run"], row["mode"]]
        cells += [fmt(row[key], scale) for _, key, _, scale in COMPARISON_METRICS]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Errors are x - x_ref; 'after settle' is t >= run.settle_time_s; chattering is "
              "the total variation of the command per second; energy is the integral of "
              "|F x_dot| dt.", ""]
    return "\n".join(lines)


def _peak_abs_force(run: Run) -> float:
    for key in ("force_applied", "force_cmd"):
        f = run.signals.get(key)
        if f is not None and np.isfinite(f).any():
            return float(np.nanmax(np.abs(f)))
    return 0.0


def plot_comparison(scenario: str, runs: list[Run], path: Path) -> Path:
    """Position error, sway and force of each controller, overlaid."""
    fig = new_figure()
    axes = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [1.0, 1.0, 1.1]})
    fig.suptitle(f"{scenario}  -  " + " vs ".join(_labels(runs)), fontsize=13,
                 fontweight="bold")
    names = _labels(runs)
    tmax = 0.0
    # Draw the largest force band first, so the smaller ones stay visible on top of it.
    order = sorted(range(len(runs)), key=lambda i: -_peak_abs_force(runs[i]))
    for z, (i, color, ls) in enumerate(_looks(runs, order)):
        run, label = runs[i], names[i]
        t = run.signals["t"]
        if len(t):
            tmax = max(tmax, float(t.max()) + sample_period(t, run.period_s))
        _error(axes[0], run, label, color, ls, z)
        _sway(axes[1], run, label, color, ls, z)
        _force(axes[2], run, label, color, ls, z)
    _finish(axes, names, tmax)
    return save(fig, path)


def _looks(runs: list[Run], order: list[int]) -> Iterator[tuple[int, str | None, str]]:
    """Each run (index, in drawing order) with its colour, the controller's own unless an
    earlier run took it, and its line style: a second run of the same controller (e.g. MIL
    and lockstep HIL) dashed."""
    used = set()
    fallback = iter(FALLBACK_COLORS)
    styles: dict[str, int] = {}
    for i in order:
        run = runs[i]
        color = CONTROLLER_COLORS.get(run.controller_kind)
        if color is None or color in used:
            color = next(fallback, None)
        used.add(color)
        ls = ("-", "--", ":", "-.")[styles.setdefault(run.controller_kind, 0) % 4]
        styles[run.controller_kind] += 1
        yield i, color, ls


def _error(ax, run: Run, label: str, color, ls: str, z: int) -> None:
    """(a) Tracking error x - x_ref [mm]."""
    sig, control = run.signals, run.summary.get("control", {})
    if has_data(sig, "x") and has_data(sig, "x_ref"):
        ax.plot(sig["t"], (sig["x"] - sig["x_ref"]) * 1e3, color=color, lw=1.4, ls=ls,
                zorder=3 + z,
                label=f"{label}: RMS {fmt(control.get('rms_error_m'), 1e3)} mm, "
                      f"after settle max "
                      f"{fmt(control.get('max_abs_error_after_settle_m'), 1e3)} mm")


def _sway(ax, run: Run, label: str, color, ls: str, z: int) -> None:
    """(b) Sway angle phi [rad]."""
    sig, control = run.signals, run.summary.get("control", {})
    if has_data(sig, "phi"):
        ax.plot(sig["t"], sig["phi"], color=color, lw=1.3, ls=ls, zorder=3 + z,
                label=f"{label}: after settle max "
                      f"{fmt(control.get('max_abs_sway_after_settle_rad'), 1e3)} mrad")


def _force(ax, run: Run, label: str, color, ls: str, z: int) -> None:
    """(c) Control effort: the force applied (else commanded), its min-max band over
    ``ENVELOPE_S`` and its low-pass (the chattering would hide the mean)."""
    sig, control, t = run.signals, run.summary.get("control", {}), run.signals["t"]
    f = sig.get("force_applied")
    if f is None or not np.isfinite(f).any():
        f = sig.get("force_cmd")
    if f is None or not np.isfinite(f).any():
        return
    period = sample_period(t, run.period_s)
    lo, hi = envelope(t, f, max(1, int(round(ENVELOPE_S / period))))
    ax.fill_between(t, lo, hi, color=color, alpha=0.18, lw=0, zorder=1 + z)
    for edge in (lo, hi):  # outlined, so overlapping bands stay apart
        ax.plot(t, edge, color=color, lw=0.8, alpha=0.9, ls=ls, zorder=5 + z)
    smooth = lowpass(t, f, period)
    ax.plot(t, f if smooth is None else smooth, color=color, lw=1.6, ls=ls, zorder=10 + z,
            label=f"{label}: {LOWPASS_HZ:g} Hz low-pass, band = "
                  f"{ENVELOPE_S * 1e3:.0f} ms min-max; chattering "
                  f"{fmt(control.get('chattering_n_per_s'))} N/s")


def _finish(axes, names: list[str], tmax: float) -> None:
    """Zero lines, labels, panel tags, legends in the table's order, the time axis."""
    ylabels = ("position error $x - x_{ref}$ [mm]", r"sway angle $\phi$ [rad]",
               "force applied F [N]")
    whats = ("Tracking error", "Sway angle", "Control effort")
    for ax, ylabel, tag, what in zip(axes, ylabels, "abc", whats):
        ax.axhline(0.0, color="0.3", lw=0.8)
        style(ax, ylabel, legend=False)
        panel_tag(ax, tag, what)
        handles, labels = ax.get_legend_handles_labels()
        if handles:  # in the table's order, not the drawing order
            pairs = sorted(zip(labels, handles), key=lambda p: names.index(p[0].split(":")[0]))
            ax.legend([h for _, h in pairs], [lab for lab, _ in pairs], loc="upper right",
                      fontsize=9, framealpha=0.85)
    bottom, top = axes[2].get_ylim()
    axes[2].set_ylim(bottom, top + 0.3 * (top - bottom))  # the legend above the bands
    axes[-1].set_xlabel("time t [s]")
    if tmax > 0:
        axes[-1].set_xlim(0.0, tmax)
