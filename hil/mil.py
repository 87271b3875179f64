"""Model-in-the-loop: the crane FMU and the controller in one process, one step per cycle.

Cycle k, at t_k = k T:
  1. read the plant state at t_k; quantise position and angle as the encoder frames do;
  2. the law computes u[k] from them and the reference at t_k;
  3. the drive applies, over [t_k, t_k+1), the command u[k - delay_cycles] quantised to the
     frame's force resolution and clipped to the force limit;
  4. the FMU advances by T with that force and the disturbances and payload at t_k.
This is the timing a CiA 402 drive in a cyclic synchronous mode gives the CAN bench.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controller import make_law
from hil.bus_effects import CommandDelay, clip, quantise
from hil.disturbance import DisturbanceSignal
from hil.metrics import control_metrics
from hil.plant import CranePlant
from hil.scenario import Scenario

SIGNAL_COLUMNS = ("t", "x", "phi", "x_dot", "phi_dot", "x_ref", "force_cmd", "force_applied",
                  "sigma", "eta_x", "eta_phi", "payload_mass")

Progress = Callable[[int, int], None]


@dataclass
class RunResult:
    """Signals (one row per cycle, columns SIGNAL_COLUMNS) and the summary dict."""

    signals: np.ndarray
    summary: dict
    controller: np.ndarray | None = None  # rows of CONTROLLER_COLUMNS (+ thetas for AFSMC)


CONTROLLER_COLUMNS = ("seq", "t", "x_ref", "x_ref_dot", "x_ref_ddot", "force_cmd", "sigma",
                      "sigma_dot", "x_dot_est", "phi_dot_est", "w", "switching")


def n_cycles(scenario: Scenario) -> int:
    return int(round(scenario.run.duration_s / scenario.controller.period_s))


def run_mil(scenario: Scenario, fmu_path, progress: Progress | None = None) -> RunResult:
    """Runs the scenario in-process; ``progress(k, n)`` is called about every 1000 cycles."""
    period = scenario.controller.period_s
    n = n_cycles(scenario)
    law = make_law(scenario.controller)
    ref = scenario.reference
    drive = scenario.drive
    # Plant-side inputs are pure functions of t_k: evaluate them on the grid up front.
    eta_x = DisturbanceSignal(scenario.disturbance.eta_x, period, scenario.run.duration_s)
    eta_phi = DisturbanceSignal(scenario.disturbance.eta_phi, period, scenario.run.duration_s)
    inputs = list(zip(eta_x.on_grid(n), eta_phi.on_grid(n),
                      [scenario.payload(k * period) for k in range(n)]))
    delay = CommandDelay(drive.delay_cycles)
    pos_res, ang_res = drive.position_resolution_m, drive.angle_resolution_rad
    force_res, limit = drive.force_resolution_n, drive.force_limit_n
    # One append of references per cycle (the law makes a new Sample and new theta lists
    # every step, so keeping them is safe); the arrays are built after the loop.
    rows = []
    append = rows.append
    has_theta = hasattr(law, "theta_f")
    with CranePlant(fmu_path, scenario.plant.fmu_start_values(), inputs[0][2]) as plant:
        wall0 = time.perf_counter()
        for k in range(n):
            t = k * period
            x, phi, x_dot, phi_dot = plant.outputs()
            x_d, x_d_dot, x_d_ddot = ref(t)
            u = law.step(quantise(x, pos_res), quantise(phi, ang_res), x_d, x_d_dot, x_d_ddot)
            applied = clip(quantise(delay.push(u), force_res), limit)
            ex, ep, m = inputs[k]
            append((t, x, phi, x_dot, phi_dot, x_d, u, applied, ex, ep, m, x_d_dot, x_d_ddot,
                    law.last, law.theta_f if has_theta else None,
                    law.theta_g if has_theta else None))
            plant.step(period, applied, ex, ep, m)
            if progress is not None and k % 1000 == 0:
                progress(k, n)
        wall = time.perf_counter() - wall0
    if progress is not None:
        progress(n, n)
    signals = np.array([(*r[:8], r[13].sigma, *r[8:11]) for r in rows], dtype=float)
    ctrl = np.array([(k, r[0], r[5], r[11], r[12], r[6], s.sigma, s.sigma_dot, s.x_dot,
                      s.phi_dot, s.w_n, s.switching_n, *((*r[14], *r[15]) if has_theta else ()))
                     for k, r in enumerate(rows) for s in (r[13],)], dtype=float)
    return RunResult(signals, build_summary(scenario, signals, wall, mode="mil", bus="none"),
                     ctrl)


def build_summary(scenario: Scenario, signals: np.ndarray, wall_s: float, *, mode: str,
                  bus: str) -> dict:
    col = {name: signals[:, i] for i, name in enumerate(SIGNAL_COLUMNS)}
    period = scenario.controller.period_s
    cycles = len(signals)
    control = control_metrics(col["t"], col["x"], col["phi"], col["x_dot"], col["x_ref"],
                              col["force_cmd"], col["force_applied"], period,
                              scenario.run.settle_time_s)
    us_per_cycle = wall_s / cycles * 1e6 if cycles else math.nan
    return {
        "scenario": scenario.name,
        "controller": scenario.controller.kind,
        "control": control,
        "run": {
            "mode": mode,
            "bus": bus,
            "cycles": cycles,
            "period_s": period,
            "sim_s": cycles * period,
            "wall_s": wall_s,
            "us_per_cycle": us_per_cycle,
            "realtime_factor": (cycles * period) / wall_s if wall_s > 0 else math.inf,
        },
    }
