"""Control metrics of a run, computed from its per-cycle signals.

- rms_error_m: RMS of x - x_ref over the whole run;
- final_error_m: |x - x_ref| at the last sample;
- max_abs_error_after_settle_m, max_abs_sway_after_settle_rad: over t >= settle_time_s;
- peak_force_n: max |force applied by the drive|; peak_command_n: max |force command|;
- chattering_n_per_s: total variation of the force command, sum |u[k] - u[k-1]|, per second;
- energy_j: mechanical work delivered by the drive, integral of |F_applied * x_dot| dt (a drive
  without regeneration spends energy on braking too).
"""

from __future__ import annotations

import numpy as np


def control_metrics(t: np.ndarray, x: np.ndarray, phi: np.ndarray, x_dot: np.ndarray,
                    x_ref: np.ndarray, force_cmd: np.ndarray, force_applied: np.ndarray,
                    period_s: float, settle_time_s: float) -> dict[str, float]:
    err = x - x_ref
    settled = t >= settle_time_s - 1e-12
    duration = len(t) * period_s
    finite = bool(np.all(np.isfinite(np.stack([x, phi, x_dot, force_cmd, force_applied]))))
    return {
        "rms_error_m": float(np.sqrt(np.mean(err ** 2))),
        "final_error_m": float(abs(err[-1])),
        "max_abs_error_after_settle_m": float(np.max(np.abs(err[settled]))),
        "max_abs_sway_after_settle_rad": float(np.max(np.abs(phi[settled]))),
        "peak_force_n": float(np.max(np.abs(force_applied))),
        "peak_command_n": float(np.max(np.abs(force_cmd))),
        "chattering_n_per_s": float(np.sum(np.abs(np.diff(force_cmd))) / duration),
        "energy_j": float(np.sum(np.abs(force_applied * x_dot)) * period_s),
        "all_finite": finite,
    }
