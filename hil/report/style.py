"""What the figures share: sizes, colours, filtering, axes styling, saving.

The figures are drawn on ``matplotlib.figure.Figure`` objects with the Agg canvas: no pyplot,
no display, no global backend switch.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hil.report.run import Run

DPI = 120
FIGSIZE = (10, 8)
LOWPASS_HZ = 5.0  # the low-passed force drawn over the chattering (a ~100 Hz limit cycle)
ENVELOPE_S = 0.02  # window of the min-max band of the force in the comparison

# Tableau-like colours, one role each.
C_X, C_REF, C_PHI = "#1f77b4", "#444444", "#d62728"
C_APPLIED, C_CMD, C_MASS = "#2ca02c", "#98df8a", "#9467bd"
CONTROLLER_COLORS = {"afsmc": "#1f77b4", "smc": "#ff7f0e"}
FALLBACK_COLORS = ("#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf")


def has_data(sig: dict, name: str) -> bool:
    return name in sig and bool(np.isfinite(sig[name]).any())


def fill_nan(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y with NaN linearly interpolated from its finite neighbours, mask of the finite)."""
    ok = np.isfinite(y)
    if ok.all() or not ok.any():
        return y.copy(), ok
    return np.interp(t, t[ok], y[ok]), ok


def lowpass(t: np.ndarray, y: np.ndarray, period: float, cutoff_hz: float = LOWPASS_HZ):
    """Zero-phase 2nd-order Butterworth low-pass (NaN rows stay NaN); None if too short."""
    from scipy.signal import butter, sosfiltfilt

    nyquist = 0.5 / period
    filled, ok = fill_nan(t, y)
    if not ok.any() or cutoff_hz >= nyquist or len(y) < 30:
        return None
    sos = butter(2, cutoff_hz / nyquist, output="sos")
    out = sosfiltfilt(sos, filled)
    out[~ok] = np.nan
    return out


def envelope(t: np.ndarray, y: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Running (min, max) over a centred window of n samples (NaN rows stay NaN)."""
    filled, ok = fill_nan(t, y)
    if n <= 1 or len(y) < n or not ok.any():
        return y.copy(), y.copy()
    pad = np.pad(filled, (n // 2, n - 1 - n // 2), mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(pad, n)
    lo, hi = win.min(axis=1), win.max(axis=1)
    lo[~ok] = np.nan
    hi[~ok] = np.nan
    return lo, hi


def sample_period(t: np.ndarray, fallback: float | None) -> float:
    if fallback:
        return fallback
    d = np.diff(t[np.isfinite(t)])
    d = d[d > 0]
    return float(np.median(d)) if len(d) else 1e-3


def fmt(v, scale: float = 1.0) -> str:
    if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
        return "n/a"
    return f"{v * scale:.4g}"


def no_data(ax, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} recorded", transform=ax.transAxes, ha="center",
            va="center", color="0.4", fontsize=11)


def style(ax, ylabel: str, *, legend: bool = True, loc: str = "upper right") -> None:
    ax.set_ylabel(ylabel)
    ax.grid(True, which="major", alpha=0.35)
    ax.grid(True, which="minor", alpha=0.12)
    ax.minorticks_on()
    # an explicit place: "best" scans every point of every line (slow on 10^4-point runs)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc=loc, fontsize=9, framealpha=0.85)


def panel_tag(ax, tag: str, what: str) -> None:
    """'(a) what' as the panel's title, on the left, as in the paper's figures."""
    ax.set_title(f"({tag}) {what}", loc="left", fontsize=10.5, fontweight="bold", pad=4)


def new_figure(figsize=FIGSIZE) -> Figure:
    fig = Figure(figsize=figsize, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, format="png", facecolor="white")
    return path


def safe_filename(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("_") or "run"


def title(run: Run) -> str:
    mode = run.mode
    text = f"{run.scenario}  -  controller {run.controller_kind.upper()}  -  mode {mode}"
    if mode != "mil" and run.bus not in ("?", "none"):
        text += f" (bus {run.bus})"
    return text
