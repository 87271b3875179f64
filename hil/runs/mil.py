"""Model-in-the-loop: the crane FMU and the controller in one process, one step per cycle.

Cycle k, at t_k = k T:
  1. read the plant state at t_k; quantise position and angle to the units the frames carry
     (an encoder increment, a measuring unit of the angle encoder);
  2. the law computes u[k] from them and the reference at t_k;
  3. the drive applies, over [t_k, t_k+1), the command u[k - delay_cycles] quantised to one
     per mille of the rated force and clipped to the max torque (the force limit);
  4. the FMU advances by T with that force and the disturbances and payload at t_k.
This is the timing a CiA 402 drive in a cyclic synchronous mode gives the CAN bench.

The ablations of the scenario act where the drive applies them (``hil.plant.effects``):
sensor noise is added to x and phi before step 1 quantises them, the actuator's lag and rate
limit act on the force of step 3 after its clip; ``sensors.ideal_measurement`` leaves out the
quantisations and the delay of steps 1 and 3 (MIL only).

The run yields the same tables as a HIL run (the drive's and the controller's, columns as in
``hil.rundir.schema``; the columns only a bus has are NaN) and joins them into the signals
the same way.
"""

from __future__ import annotations

import gc
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from operator import attrgetter
from pathlib import Path

import numpy as np

from controller import make_law
from hil.canopen.network import load_network
from hil.canopen.od import scaling_of
from hil.config.scenario import Scenario
from hil.canopen.cia402 import ENABLE_OPERATION, SHUTDOWN, Cia402
from hil.plant.effects import Actuator, CommandDelay, SensorNoise, clip, quantise
from hil.plant.fmu import open_plant
from hil.recording.rrd import write_recording
from hil.rundir.files import write_run
from hil.rundir.schema import CONTROLLER, DRIVE, RunDir, Table
from hil.rundir.stream import write_table
from hil.rundir.summary import join_signals, mil_summary

Progress = Callable[[int, int], None]

# What the loop keeps of cycle k, in this order; the tables are built from it by name.
_LOOP_ROW = ("t", "x", "phi", "x_dot", "phi_dot", "x_meas", "phi_meas", "x_ref", "x_ref_dot",
             "x_ref_ddot", "force_cmd", "force_applied", "eta_x", "eta_phi", "payload_mass")
# The law's internals (controller.law.Sample) that the controller's table holds.
_SAMPLE = {"sigma": "sigma", "sigma_dot": "sigma_dot", "x_dot_est": "x_dot",
           "phi_dot_est": "phi_dot", "w": "w_n", "switching": "switching_n"}
# The law overwrites its Sample every step: the loop keeps a copy of these fields.
_internals = attrgetter(*_SAMPLE.values())


@dataclass
class RunResult:
    """The signals (``SIGNALS``), the summary, and the drive's and controller's tables."""

    signals: Table
    summary: dict
    drive: Table
    controller: Table


def _operation_enabled_statusword() -> int:
    """What a drive enabled throughout reports: a CiA 402 drive after Shutdown, Enable."""
    sm = Cia402()
    sm.apply_controlword(SHUTDOWN)
    sm.apply_controlword(ENABLE_OPERATION)
    return sm.statusword


def run_mil(scenario: Scenario, fmu_path, progress: Progress | None = None) -> RunResult:
    """Runs the scenario in-process; ``progress(k, n)`` is called about every 1000 cycles.
    ``fmu_path``: the project's crane FMU, the plant unless the scenario names its own."""
    period = scenario.controller.period_s
    n = scenario.n_cycles
    law = make_law(scenario.controller)
    ref = scenario.reference
    drive = scenario.drive
    # Plant-side inputs are pure functions of t_k: evaluate them on the grid up front.
    eta_x, eta_phi = scenario.disturbance_signals()
    inputs = list(zip(eta_x.on_grid(n), eta_phi.on_grid(n),
                      [scenario.payload(k * period) for k in range(n)]))
    q, delay, measured, actuate = _effects(scenario)
    # the units of the network's object dictionaries, as the master reads them back
    units = scaling_of(load_network(scenario.network))
    pos_res, ang_res = units.position_m_per_increment, units.angle_rad_per_unit
    force_res = units.force_n_per_permille
    limit = units.force_limit_permille(drive.force_limit_n) * force_res
    # One tuple per cycle in each (one long tuple built by unpacking costs more than three).
    rows, internals, adaptive = [], [], []
    append, keep_internals, keep_adaptive = rows.append, internals.append, adaptive.append
    step, adaptive_values = law.step, law.adaptive_values
    with open_plant(scenario, fmu_path) as plant, \
            _gc_paused():
        outputs, advance, push = plant.outputs, plant.step, delay.push
        wall0 = time.perf_counter()
        for k in range(n):
            t = k * period
            x, phi, x_dot, phi_dot = outputs()
            x_d, x_d_dot, x_d_ddot = ref(t)
            x_n, phi_n = measured(k, x, phi)
            x_q, phi_q = q(x_n, pos_res), q(phi_n, ang_res)
            u = step(x_q, phi_q, x_d, x_d_dot, x_d_ddot)
            applied = actuate(clip(q(push(u), force_res), limit))
            ex, ep, m = inputs[k]
            append((t, x, phi, x_dot, phi_dot, x_q, phi_q, x_d, x_d_dot, x_d_ddot, u, applied,
                    ex, ep, m))
            keep_internals(_internals(law.last))
            keep_adaptive(adaptive_values())
            advance(period, applied, ex, ep, m)
            if progress is not None and k % 1000 == 0:
                progress(k, n)
        wall = time.perf_counter() - wall0
    if progress is not None:
        progress(n, n)
    drive_table, controller_table = _tables(rows, internals, adaptive, law.adaptive_names,
                                            period)
    signals = join_signals(drive_table, controller_table)
    return RunResult(signals, mil_summary(scenario, signals, wall), drive_table,
                     controller_table)


def _exact(value: float, resolution: float) -> float:
    """``quantise`` left out (ideal measurement): the value itself."""
    return value


def _effects(scenario: Scenario):
    """(the quantisation, the command's delay, the sensors, the actuator) of the loop, as
    the drive applies them or as the ablations of the scenario change them."""
    period, ideal = scenario.period_s, scenario.sensors.ideal_measurement
    return (_exact if ideal else quantise,
            CommandDelay(0 if ideal else scenario.drive.delay_cycles),
            SensorNoise.of(scenario.sensors.noise, period, scenario.n_cycles).measured,
            Actuator.of(scenario.drive.actuator, period).apply)


@contextmanager
def _gc_paused() -> Iterator[None]:
    """The cyclic garbage collector off for the loop, as in the controller node. The loop
    makes no reference cycles, but the three tuples it keeps per cycle trigger a collection
    every few hundred cycles: a few tenths of a microsecond per cycle in all."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _columns(names, rows) -> dict[str, np.ndarray]:
    return dict(zip(names, np.array(rows, dtype=float).reshape(len(rows), len(names)).T))


def _tables(rows, internals, adaptive, adaptive_names, period) -> tuple[Table, Table]:
    n = len(rows)
    loop = _columns(_LOOP_ROW, rows)
    seq = np.arange(n, dtype=float)
    drive = DRIVE.from_columns({
        **loop, "seq": seq, "statusword": np.full(n, float(_operation_enabled_statusword())),
        "dt": np.full(n, period), "rpdo_on_time": np.ones(n), "own_timer": np.zeros(n),
    }, n)
    schema = CONTROLLER.extended(adaptive_names)
    columns = {**loop, "seq": seq, **_columns(_SAMPLE, internals),
               **_columns(adaptive_names, adaptive)}
    return drive, schema.from_columns(columns, n)


def write_mil(out: str | Path, result: RunResult, record: bool = True) -> RunDir:
    """Writes a MIL run's signals.csv, summary.json, the controller's table (controller.arrow,
    as a HIL run's: the law's internals the report's diagnostics draw) and (``record``)
    recording.rrd."""
    rd = RunDir(write_run(out, result.signals, result.summary))
    write_table(rd.node_table("controller"), "controller", result.controller)
    if record:
        write_recording(rd.recording, str(uuid.uuid4()),
                        {"drive": result.drive, "controller": result.controller})
    return rd
