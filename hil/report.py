"""PNG figures of run directories, after the paper's Fig. 3, 4 and 5, and a comparison table.

``write_report(run_dirs, out)`` writes, into ``out`` (default: the first run dir / "report"):

- ``<name>_paper.png`` for every run: (a) trolley position x and reference x_ref, (b) sway
  angle phi, (c) control effort (force applied by the drive, the command lighter) and, when
  the payload mass varies (Fig. 5), (d) payload mass;
- ``<name>_timing.png`` for every HIL run (a run dir with ``controller.npz``): SYNC lateness,
  RTT and compute time of the controller, the SYNC period seen by the drive, and a
  histogram of the SYNC lateness;
- for every scenario given with two or more controllers: ``<scenario>_comparison.png``
  (position error, sway and force per controller overlaid) and ``<scenario>_comparison.md``
  (the control metrics per controller; also printed).

``<name>`` is the run directory's name. Rows with NaN (a HIL cycle one side did not record)
are left out of the lines; a missing column leaves its curve or panel out. The figures are
drawn on ``matplotlib.figure.Figure`` objects with the Agg canvas: no pyplot, no display, no
global backend switch.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hil.errors import CraneHilError
from hil.output import read_signals

DPI = 120
FIGSIZE = (10, 8)
LOWPASS_HZ = 5.0  # the low-passed force drawn over the chattering (a ~100 Hz limit cycle)
ENVELOPE_S = 0.02  # window of the min-max band of the force in the comparison
TIMING_COLUMNS = ("sync_lateness_us", "rtt_us", "compute_us")  # of controller.npz

# Tableau-like colours, one role each.
C_X, C_REF, C_PHI = "#1f77b4", "#444444", "#d62728"
C_APPLIED, C_CMD, C_MASS = "#2ca02c", "#98df8a", "#9467bd"
CONTROLLER_COLORS = {"afsmc": "#1f77b4", "smc": "#ff7f0e"}
FALLBACK_COLORS = ("#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf")

# (label, summary key, display unit, scale from SI) of the comparison table.
COMPARISON_METRICS = (
    ("tracking RMS error", "rms_error_m", "mm", 1e3),
    ("max error after settle", "max_abs_error_after_settle_m", "mm", 1e3),
    ("max sway after settle", "max_abs_sway_after_settle_rad", "mrad", 1e3),
    ("peak force", "peak_force_n", "N", 1.0),
    ("chattering", "chattering_n_per_s", "N/s", 1.0),
    ("energy", "energy_j", "J", 1.0),
)


@dataclass
class Run:
    """One run directory, loaded."""

    path: Path
    name: str
    summary: dict
    signals: dict[str, np.ndarray]
    controller: dict[str, np.ndarray] | None = None
    drive: dict[str, np.ndarray] | None = None

    @property
    def scenario(self) -> str:
        return str(self.summary.get("scenario") or "unnamed")

    @property
    def controller_kind(self) -> str:
        return str(self.summary.get("controller") or "?")

    @property
    def mode(self) -> str:
        return str(self.summary.get("run", {}).get("mode") or "?")

    @property
    def bus(self) -> str:
        return str(self.summary.get("run", {}).get("bus") or "?")

    @property
    def period_s(self) -> float | None:
        p = self.summary.get("run", {}).get("period_s")
        return float(p) if isinstance(p, int | float) and p > 0 else None


# ----------------------------------------------------------------------------- loading


def _load_npz(path: Path) -> dict[str, np.ndarray] | None:
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as z:
        if "rows" not in z or "columns" not in z:
            return None
        columns = [str(c) for c in z["columns"]]
        rows = np.asarray(z["rows"], dtype=float).reshape(-1, len(columns))
    return {c: rows[:, i] for i, c in enumerate(columns)}


def load_run(path: str | Path) -> Run:
    """Reads a run directory (signals.csv and summary.json; the nodes' .npz when present)."""
    path = Path(path)
    csv, js = path / "signals.csv", path / "summary.json"
    if not path.is_dir():
        raise CraneHilError(f"{path}: not a run directory")
    if not csv.is_file():
        raise CraneHilError(f"{path}: no signals.csv (not a run directory?)")
    try:
        summary = json.loads(js.read_text()) if js.is_file() else {}
    except json.JSONDecodeError as exc:
        raise CraneHilError(f"{js}: invalid JSON: {exc}") from exc
    raw = read_signals(csv)
    signals = {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in raw.items()}
    if "t" not in signals:
        raise CraneHilError(f"{csv}: no column t")
    keep = np.isfinite(signals["t"])  # a row without a time cannot be drawn
    signals = {k: v[keep] for k, v in signals.items()}
    return Run(path=path, name=path.resolve().name, summary=summary, signals=signals,
               controller=_load_npz(path / "controller.npz"), drive=_load_npz(path / "drive.npz"))


# ----------------------------------------------------------------------------- helpers


def _has_data(sig: dict, name: str) -> bool:
    return name in sig and bool(np.isfinite(sig[name]).any())


def _fill_nan(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y with NaN linearly interpolated from its finite neighbours, mask of the finite)."""
    ok = np.isfinite(y)
    if ok.all() or not ok.any():
        return y.copy(), ok
    return np.interp(t, t[ok], y[ok]), ok


def _lowpass(t: np.ndarray, y: np.ndarray, period: float, cutoff_hz: float = LOWPASS_HZ):
    """Zero-phase 2nd-order Butterworth low-pass (NaN rows stay NaN); None if too short."""
    from scipy.signal import butter, sosfiltfilt

    nyquist = 0.5 / period
    filled, ok = _fill_nan(t, y)
    if not ok.any() or cutoff_hz >= nyquist or len(y) < 30:
        return None
    sos = butter(2, cutoff_hz / nyquist, output="sos")
    out = sosfiltfilt(sos, filled)
    out[~ok] = np.nan
    return out


def _envelope(t: np.ndarray, y: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Running (min, max) over a centred window of n samples (NaN rows stay NaN)."""
    filled, ok = _fill_nan(t, y)
    if n <= 1 or len(y) < n or not ok.any():
        return y.copy(), y.copy()
    pad = np.pad(filled, (n // 2, n - 1 - n // 2), mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(pad, n)
    lo, hi = win.min(axis=1), win.max(axis=1)
    lo[~ok] = np.nan
    hi[~ok] = np.nan
    return lo, hi


def _sample_period(t: np.ndarray, fallback: float | None) -> float:
    if fallback:
        return fallback
    d = np.diff(t[np.isfinite(t)])
    d = d[d > 0]
    return float(np.median(d)) if len(d) else 1e-3


def _fmt(v, scale: float = 1.0) -> str:
    if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
        return "n/a"
    return f"{v * scale:.4g}"


def _no_data(ax, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} recorded", transform=ax.transAxes, ha="center",
            va="center", color="0.4", fontsize=11)


def _style(ax, ylabel: str, *, legend: bool = True, loc: str = "upper right") -> None:
    ax.set_ylabel(ylabel)
    ax.grid(True, which="major", alpha=0.35)
    ax.grid(True, which="minor", alpha=0.12)
    ax.minorticks_on()
    # an explicit place: "best" scans every point of every line (slow on 10^4-point runs)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc=loc, fontsize=9, framealpha=0.85)


def _panel_tag(ax, tag: str, what: str) -> None:
    """'(a) what' as the panel's title, on the left, as in the paper's figures."""
    ax.set_title(f"({tag}) {what}", loc="left", fontsize=10.5, fontweight="bold", pad=4)


def _new_figure(figsize=FIGSIZE) -> Figure:
    fig = Figure(figsize=figsize, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, format="png", facecolor="white")
    return path


def _safe_filename(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("_") or "run"


def _title(run: Run) -> str:
    mode = run.mode
    text = f"{run.scenario}  -  controller {run.controller_kind.upper()}  -  mode {mode}"
    if mode != "mil" and run.bus not in ("?", "none"):
        text += f" (bus {run.bus})"
    return text


# ----------------------------------------------------------------------------- paper figure


def _payload_varies(sig: dict) -> bool:
    if not _has_data(sig, "payload_mass"):
        return False
    m = sig["payload_mass"][np.isfinite(sig["payload_mass"])]
    return float(m.max() - m.min()) > 1e-9


def plot_paper(run: Run, path: Path) -> Path:
    """(a) position and reference, (b) sway, (c) control effort, (d) payload if it varies."""
    sig = run.signals
    t = sig["t"]
    with_mass = _payload_varies(sig)
    n = 4 if with_mass else 3
    ratios = [1.0, 1.0, 1.1] + ([0.6] if with_mass else [])
    fig = _new_figure((10, 9) if with_mass else FIGSIZE)
    axes = fig.subplots(n, 1, sharex=True, gridspec_kw={"height_ratios": ratios})
    fig.suptitle(_title(run), fontsize=13, fontweight="bold")
    control = run.summary.get("control", {})

    # (a) position
    ax = axes[0]
    if _has_data(sig, "x_ref"):
        ax.plot(t, sig["x_ref"], color=C_REF, lw=1.4, ls="--", label="reference $x_{ref}$")
    if _has_data(sig, "x"):
        ax.plot(t, sig["x"], color=C_X, lw=1.6, label="trolley position $x$")
    if not (_has_data(sig, "x") or _has_data(sig, "x_ref")):
        _no_data(ax, "position")
    notes = []
    if "rms_error_m" in control:
        notes.append(f"RMS error {_fmt(control['rms_error_m'], 1e3)} mm")
    if "max_abs_error_after_settle_m" in control:
        notes.append(f"max error after settle {_fmt(control['max_abs_error_after_settle_m'], 1e3)} mm")
    if notes:
        ax.text(0.99, 0.05, "\n".join(notes), transform=ax.transAxes, ha="right", va="bottom",
                fontsize=9, bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.9))
    _style(ax, "trolley position [m]", loc="upper left")
    _panel_tag(ax, "a", "Trolley position")

    # (b) sway
    ax = axes[1]
    if _has_data(sig, "phi"):
        ax.plot(t, sig["phi"], color=C_PHI, lw=1.3, label=r"sway angle $\phi$")
        ax.axhline(0.0, color="0.3", lw=0.8)
        sec = ax.secondary_yaxis("right", functions=(np.degrees, np.radians))
        sec.set_ylabel("[deg]")
    else:
        _no_data(ax, "sway angle")
    if "max_abs_sway_after_settle_rad" in control:
        ax.text(0.99, 0.93, f"max sway after settle "
                f"{_fmt(control['max_abs_sway_after_settle_rad'], 1e3)} mrad",
                transform=ax.transAxes, ha="right", va="top", fontsize=9,
                bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.9))
    _style(ax, r"sway angle $\phi$ [rad]", legend=False)
    _panel_tag(ax, "b", "Sway angle")

    # (c) control effort
    ax = axes[2]
    _plot_force(ax, t, sig, _sample_period(t, run.period_s))
    _panel_tag(ax, "c", "Control effort")

    # (d) payload mass
    if with_mass:
        ax = axes[3]
        ax.plot(t, sig["payload_mass"], color=C_MASS, lw=1.6, label="payload mass $m$")
        m = sig["payload_mass"][np.isfinite(sig["payload_mass"])]
        pad = 0.12 * (m.max() - m.min())
        ax.set_ylim(m.min() - pad, m.max() + pad)
        _style(ax, "payload mass [kg]", legend=False)
        _panel_tag(ax, "d", "Payload mass")
    axes[-1].set_xlabel("time t [s]")
    if len(t):
        axes[-1].set_xlim(float(t.min()), float(t.max()) + _sample_period(t, run.period_s))
    return _save(fig, path)


def _plot_force(ax, t: np.ndarray, sig: dict, period: float) -> None:
    has_app, has_cmd = _has_data(sig, "force_applied"), _has_data(sig, "force_cmd")
    if not (has_app or has_cmd):
        _no_data(ax, "force")
        _style(ax, "force [N]")
        return
    if has_cmd:
        ax.plot(t, sig["force_cmd"], color=C_CMD, lw=0.6, alpha=0.8, label="force command")
    main = sig["force_applied"] if has_app else sig["force_cmd"]
    if has_app:
        ax.plot(t, main, color=C_APPLIED, lw=0.6, alpha=0.9, label="force applied by the drive")
    smooth = _lowpass(t, main, period)
    if smooth is not None:
        ax.plot(t, smooth, color="#0b4d0b", lw=1.5,
                label=f"{'applied' if has_app else 'command'}, {LOWPASS_HZ:g} Hz low-pass")
    ax.axhline(0.0, color="0.3", lw=0.8)
    # The start-up command (~2.6 kN) would flatten the plot: scale to what the drive applies.
    a = np.abs(main[np.isfinite(main)])
    c = np.abs(sig["force_cmd"][np.isfinite(sig["force_cmd"])]) if has_cmd else np.array([0.0])
    # (the command matters where the drive can follow it: its start-up peak only as a note)
    lim = 1.12 * max(float(a.max()) if len(a) else 0.0,
                     float(np.percentile(c, 95.0 if has_app else 99.0)), 1e-3)
    ax.set_ylim(-lim, lim)
    if has_cmd and c.max() > lim:
        k = int(np.nanargmax(np.abs(sig["force_cmd"])))
        ax.text(0.99, 0.05, f"command off scale: peak {sig['force_cmd'][k]:.4g} N at "
                f"t = {t[k]:.3f} s", transform=ax.transAxes, ha="right", va="bottom",
                fontsize=8.5, color="0.25",
                bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.9))
    _style(ax, "control effort F [N]")


# ----------------------------------------------------------------------------- timing figure


def _percentile_text(v: np.ndarray, unit: str = "us") -> str:
    v = v[np.isfinite(v)]
    if not len(v):
        return "no data"
    return (f"p50 {np.percentile(v, 50):.4g}, p99 {np.percentile(v, 99):.4g}, "
            f"max {v.max():.4g} {unit}")


def plot_timing(run: Run, path: Path) -> Path:
    """SYNC lateness, RTT and compute vs t; SYNC period at the drive; lateness histogram."""
    ctl = run.controller or {}
    drv = run.drive or {}
    fig = _new_figure()
    (ax_late, ax_rtt), (ax_per, ax_hist) = fig.subplots(2, 2)
    fig.suptitle(f"{_title(run)}  -  timing", fontsize=13, fontweight="bold")
    t_c = ctl.get("t", np.arange(len(ctl.get("seq", []))) * (run.period_s or 1e-3))

    # (a) SYNC lateness
    late = ctl.get("sync_lateness_us")
    if late is not None and np.isfinite(late).any():
        ax_late.plot(t_c, late, color="#1f77b4", lw=0.6,
                     label=f"SYNC sent - tick due\n  ({_percentile_text(late)})")
        v = late[np.isfinite(late)]
        if v.max() - v.min() < 1e-9:  # lockstep: a flat line, give it some room
            ax_late.set_ylim(v.min() - 1.0, v.max() + 1.0)
        else:
            bottom, top = ax_late.get_ylim()
            ax_late.set_ylim(bottom, top + 0.35 * (top - bottom))  # room for the legend
        _style(ax_late, "SYNC lateness [us]", legend=False)
        ax_late.legend(loc="upper right", fontsize=8, framealpha=0.85)
    else:
        _no_data(ax_late, "SYNC lateness")
        _style(ax_late, "SYNC lateness [us]")
    ax_late.set_xlabel("time t [s]")
    _panel_tag(ax_late, "a", "SYNC lateness at the controller")

    # (b) RTT and compute, log y (a few slow cycles would hide the others on a linear axis)
    drew = False
    for key, label, color in (("rtt_us", "RTT: SYNC sent -> both TPDOs in", "#ff7f0e"),
                              ("compute_us", "compute (control law)", "#9467bd")):
        v = ctl.get(key)
        if v is None:
            continue
        pos = np.where(np.isfinite(v) & (v > 0), v, np.nan)
        if np.isfinite(pos).any():
            ax_rtt.plot(t_c, pos, color=color, lw=0.5, alpha=0.85,
                        label=f"{label}\n  ({_percentile_text(v)})")
            drew = True
    if drew:
        ax_rtt.set_yscale("log")
        bottom, top = ax_rtt.get_ylim()
        ax_rtt.set_ylim(bottom, top * 30)  # room for the legend above the spikes
    else:
        _no_data(ax_rtt, "RTT or compute time")
    _style(ax_rtt, "time [us] (log)", legend=False)
    if ax_rtt.get_legend_handles_labels()[0]:
        ax_rtt.legend(loc="upper right", fontsize=8, framealpha=0.85)
    ax_rtt.set_xlabel("time t [s]")
    _panel_tag(ax_rtt, "b", "Round trip and compute time")

    # (c) SYNC period at the drive
    dt = drv.get("dt")
    if dt is not None and (dt > 0).any():
        t_d = drv.get("t", np.arange(len(dt)) * (run.period_s or 1e-3))
        own = drv.get("own_timer", np.zeros_like(dt))
        period_us = np.where(dt > 0, dt * 1e6, np.nan)
        sync = np.where(own == 0, period_us, np.nan)
        if run.period_s:
            ax_per.axhline(run.period_s * 1e6, color="0.2", ls="--", lw=0.9, zorder=1,
                           label=f"nominal {run.period_s * 1e6:.0f} us")
        ax_per.plot(t_d, sync, color="#2ca02c", lw=0.8, zorder=2,
                    label=f"between SYNCs received\n  ({_percentile_text(sync)})")
        if (own != 0).any():
            ax_per.plot(t_d, np.where(own != 0, period_us, np.nan), color="0.5", lw=0.6,
                        zorder=2, label="drive on its own timer (no SYNC)")
        finite = period_us[np.isfinite(period_us)]
        if finite.max() - finite.min() < 1e-6:  # lockstep: a flat line, give it some room
            mid = float(finite.mean())
            ax_per.set_ylim(mid * 0.9, mid * 1.1)
        else:
            bottom, top = ax_per.get_ylim()
            ax_per.set_ylim(bottom, top + 0.35 * (top - bottom))
        _style(ax_per, "SYNC period [us]", legend=False)
        ax_per.legend(loc="upper right", fontsize=8, framealpha=0.85)
    else:
        _no_data(ax_per, "SYNC period at the drive")
        _style(ax_per, "SYNC period [us]")
    ax_per.set_xlabel("time t [s]")
    _panel_tag(ax_per, "c", "SYNC period at the drive")

    # (d) histogram of SYNC lateness
    if late is not None and np.isfinite(late).any():
        v = late[np.isfinite(late)]
        lo, hi = float(v.min()), float(v.max())
        if hi - lo < 1e-9:
            bins = np.array([lo - 0.5, hi + 0.5])
        else:
            bins = np.linspace(lo, hi, 60)
        ax_hist.hist(v, bins=bins, color="#1f77b4", edgecolor="white", linewidth=0.4)
        ax_hist.set_yscale("log")
        ax_hist.set_title(f"{len(v)} SYNCs", fontsize=9, loc="right")
        if run.mode == "lockstep":
            ax_hist.text(0.5, 0.6, "lockstep: time is virtual, SYNCs are never late",
                         transform=ax_hist.transAxes, ha="center", fontsize=9, color="0.3")
    else:
        _no_data(ax_hist, "SYNC lateness")
    ax_hist.set_xlabel("SYNC lateness [us]")
    _style(ax_hist, "SYNC count (log)", legend=False)
    _panel_tag(ax_hist, "d", "SYNC lateness histogram")
    tmax = max([float(np.nanmax(a)) for a in (t_c, drv.get("t", np.array([])))
                if len(a) and np.isfinite(a).any()], default=0.0)
    if tmax > 0:
        for ax in (ax_late, ax_rtt, ax_per):
            ax.set_xlim(0.0, tmax + (run.period_s or 0.0))
    return _save(fig, path)


# ----------------------------------------------------------------------------- comparison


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
        cells += [_fmt(row[key], scale) for _, key, _, scale in COMPARISON_METRICS]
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
    fig = _new_figure()
    axes = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [1.0, 1.0, 1.1]})
    fig.suptitle(f"{scenario}  -  " + " vs ".join(_labels(runs)), fontsize=13,
                 fontweight="bold")
    used = set()
    tmax = 0.0
    fallback = iter(FALLBACK_COLORS)
    styles: dict[str, int] = {}
    # Draw the largest force band first, so the smaller ones stay visible on top of it.
    order = sorted(range(len(runs)), key=lambda i: -_peak_abs_force(runs[i]))
    for z, i in enumerate(order):
        run, label = runs[i], _labels(runs)[i]
        sig, t = run.signals, run.signals["t"]
        if len(t):
            tmax = max(tmax, float(t.max()) + _sample_period(t, run.period_s))
        color = CONTROLLER_COLORS.get(run.controller_kind)
        if color is None or color in used:
            color = next(fallback, None)
        used.add(color)
        # a second run of the same controller (e.g. MIL and lockstep HIL): dashed
        ls = ("-", "--", ":", "-.")[styles.setdefault(run.controller_kind, 0) % 4]
        styles[run.controller_kind] += 1
        control = run.summary.get("control", {})
        if _has_data(sig, "x") and _has_data(sig, "x_ref"):
            axes[0].plot(t, (sig["x"] - sig["x_ref"]) * 1e3, color=color, lw=1.4, ls=ls,
                         zorder=3 + z,
                         label=f"{label}: RMS {_fmt(control.get('rms_error_m'), 1e3)} mm, "
                               f"after settle max "
                               f"{_fmt(control.get('max_abs_error_after_settle_m'), 1e3)} mm")
        if _has_data(sig, "phi"):
            axes[1].plot(t, sig["phi"], color=color, lw=1.3, ls=ls, zorder=3 + z,
                         label=f"{label}: after settle max "
                               f"{_fmt(control.get('max_abs_sway_after_settle_rad'), 1e3)} mrad")
        f = sig.get("force_applied")
        if f is None or not np.isfinite(f).any():
            f = sig.get("force_cmd")
        if f is not None and np.isfinite(f).any():
            period = _sample_period(t, run.period_s)
            lo, hi = _envelope(t, f, max(1, int(round(ENVELOPE_S / period))))
            axes[2].fill_between(t, lo, hi, color=color, alpha=0.18, lw=0, zorder=1 + z)
            for edge in (lo, hi):  # outlined, so overlapping bands stay apart
                axes[2].plot(t, edge, color=color, lw=0.8, alpha=0.9, ls=ls, zorder=5 + z)
            smooth = _lowpass(t, f, period)
            axes[2].plot(t, f if smooth is None else smooth, color=color, lw=1.6, ls=ls,
                         zorder=10 + z,
                         label=f"{label}: {LOWPASS_HZ:g} Hz low-pass, band = "
                               f"{ENVELOPE_S * 1e3:.0f} ms min-max; chattering "
                               f"{_fmt(control.get('chattering_n_per_s'))} N/s")
    names = _labels(runs)
    ylabels = ("position error $x - x_{ref}$ [mm]", r"sway angle $\phi$ [rad]",
               "force applied F [N]")
    whats = ("Tracking error", "Sway angle", "Control effort")
    for ax, ylabel, tag, what in zip(axes, ylabels, "abc", whats):
        ax.axhline(0.0, color="0.3", lw=0.8)
        _style(ax, ylabel, legend=False)
        _panel_tag(ax, tag, what)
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
    return _save(fig, path)


# ----------------------------------------------------------------------------- entry point


def write_report(run_dirs: list[Path], out: Path | None = None) -> list[Path]:
    """Writes the figures (and comparison tables) of the run dirs into ``out``.

    ``out`` defaults to the first run dir / "report". Returns the files written, in order, and
    prints one line per file (and each comparison table).
    """
    if not run_dirs:
        raise CraneHilError("report: no run directory given")
    runs = [load_run(d) for d in run_dirs]
    out = Path(out) if out is not None else Path(run_dirs[0]) / "report"
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def done(path: Path) -> None:
        written.append(path)
        print(f"wrote {path}")

    names: dict[str, int] = {}
    for run in runs:
        base = _safe_filename(run.name)
        names[base] = names.get(base, 0) + 1
        if names[base] > 1:  # two dirs with the same name: do not overwrite
            base = f"{base}_{names[base]}"
        done(plot_paper(run, out / f"{base}_paper.png"))
        if run.controller is not None and any(k in run.controller for k in TIMING_COLUMNS):
            done(plot_timing(run, out / f"{base}_timing.png"))

    by_scenario: dict[str, list[Run]] = {}
    for run in runs:
        by_scenario.setdefault(run.scenario, []).append(run)
    for scenario, group in by_scenario.items():
        if len({r.controller_kind for r in group}) < 2:
            continue
        group = sorted(group, key=lambda r: (r.controller_kind, r.name))
        base = _safe_filename(scenario)
        table = comparison_table(scenario, group)
        print(table)
        md = out / f"{base}_comparison.md"
        md.write_text(table)
        done(plot_comparison(scenario, group, out / f"{base}_comparison.png"))
        done(md)
    return written
