"""The paper's figure of one run: (a) trolley position x and reference x_ref, (b) sway angle
phi, (c) control effort (force applied by the drive, the command lighter) and, when the
payload mass varies (Fig. 5), (d) payload mass."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hil.report.run import Run
from hil.report.style import (C_APPLIED, C_CMD, C_MASS, C_PHI, C_REF, C_X, FIGSIZE, LOWPASS_HZ,
                              fmt, has_data, lowpass, new_figure, no_data, panel_tag,
                              sample_period, save, style, title)


def _payload_varies(sig: dict) -> bool:
    if not has_data(sig, "payload_mass"):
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
    fig = new_figure((10, 9) if with_mass else FIGSIZE)
    axes = fig.subplots(n, 1, sharex=True, gridspec_kw={"height_ratios": ratios})
    fig.suptitle(title(run), fontsize=13, fontweight="bold")
    control = run.summary.get("control", {})
    _position(axes[0], t, sig, control)
    _sway(axes[1], t, sig, control)
    _plot_force(axes[2], t, sig, sample_period(t, run.period_s))
    panel_tag(axes[2], "c", "Control effort")
    if with_mass:
        _payload(axes[3], t, sig)
    axes[-1].set_xlabel("time t [s]")
    if len(t):
        axes[-1].set_xlim(float(t.min()), float(t.max()) + sample_period(t, run.period_s))
    return save(fig, path)


def _note_box(ax, text: str, y: float, va: str, fontsize: float = 9) -> None:
    """A note at the right of a panel, in a white box."""
    ax.text(0.99, y, text, transform=ax.transAxes, ha="right", va=va, fontsize=fontsize,
            bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.9))


def _position(ax, t: np.ndarray, sig: dict, control: dict) -> None:
    """(a) Trolley position x and the reference x_ref, with the tracking error's figures."""
    if has_data(sig, "x_ref"):
        ax.plot(t, sig["x_ref"], color=C_REF, lw=1.4, ls="--", label="reference $x_{ref}$")
    if has_data(sig, "x"):
        ax.plot(t, sig["x"], color=C_X, lw=1.6, label="trolley position $x$")
    if not (has_data(sig, "x") or has_data(sig, "x_ref")):
        no_data(ax, "position")
    notes = []
    if "rms_error_m" in control:
        notes.append(f"RMS error {fmt(control['rms_error_m'], 1e3)} mm")
    if "max_abs_error_after_settle_m" in control:
        notes.append(f"max error after settle {fmt(control['max_abs_error_after_settle_m'], 1e3)} mm")
    if notes:
        _note_box(ax, "\n".join(notes), 0.05, "bottom")
    style(ax, "trolley position [m]", loc="upper left")
    panel_tag(ax, "a", "Trolley position")


def _sway(ax, t: np.ndarray, sig: dict, control: dict) -> None:
    """(b) Sway angle phi [rad] (degrees on the right axis)."""
    if has_data(sig, "phi"):
        ax.plot(t, sig["phi"], color=C_PHI, lw=1.3, label=r"sway angle $\phi$")
        ax.axhline(0.0, color="0.3", lw=0.8)
        sec = ax.secondary_yaxis("right", functions=(np.degrees, np.radians))
        sec.set_ylabel("[deg]")
    else:
        no_data(ax, "sway angle")
    if "max_abs_sway_after_settle_rad" in control:
        _note_box(ax, f"max sway after settle "
                      f"{fmt(control['max_abs_sway_after_settle_rad'], 1e3)} mrad", 0.93, "top")
    style(ax, r"sway angle $\phi$ [rad]", legend=False)
    panel_tag(ax, "b", "Sway angle")


def _payload(ax, t: np.ndarray, sig: dict) -> None:
    """(d) Payload mass, when it varies (Fig. 5)."""
    ax.plot(t, sig["payload_mass"], color=C_MASS, lw=1.6, label="payload mass $m$")
    m = sig["payload_mass"][np.isfinite(sig["payload_mass"])]
    pad = 0.12 * (m.max() - m.min())
    ax.set_ylim(m.min() - pad, m.max() + pad)
    style(ax, "payload mass [kg]", legend=False)
    panel_tag(ax, "d", "Payload mass")


def _plot_force(ax, t: np.ndarray, sig: dict, period: float) -> None:
    has_app, has_cmd = has_data(sig, "force_applied"), has_data(sig, "force_cmd")
    if not (has_app or has_cmd):
        no_data(ax, "force")
        style(ax, "force [N]")
        return
    if has_cmd:
        ax.plot(t, sig["force_cmd"], color=C_CMD, lw=0.6, alpha=0.8, label="force command")
    main = sig["force_applied"] if has_app else sig["force_cmd"]
    if has_app:
        ax.plot(t, main, color=C_APPLIED, lw=0.6, alpha=0.9, label="force applied by the drive")
    smooth = lowpass(t, main, period)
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
    style(ax, "control effort F [N]")
