"""One point of a sweep, run where Ray puts it, as one row of ``results.parquet``.

The worker gets the point's resolved scenario as data and the FMU's bytes (from the object
store, once per worker: the file is written under the worker's temporary directory, named by
its hash) and runs exactly what ``crane-hil mil`` runs (``hil.runs.mil.run_mil``), or a
lockstep HIL run on the virtual bus; its row holds the ``control`` section of the summary.
Any error is the row's ``error`` (one line), never an exception out of the task: a failed
point is a result.
"""

from __future__ import annotations

import hashlib
import math
import os
import socket
import tempfile
import time
from pathlib import Path

from controller.assumptions import assumption_warnings
from hil.config.loader import load_dataclass
from hil.config.scenario import Scenario, memory_problems
from hil.errors import ConfigError
from hil.rundir.metrics import law_diagnostics
from hil.rundir.schema import DIAG_PREFIX, METRIC_PREFIX, PARAM_PREFIX, RESULT_DIAGNOSTICS, \
    RESULT_METRICS

# The sway the AFSMC's assumptions are checked over: the start's, and at least this [rad].
OPERATING_SWAY_RAD = 0.2

_FMUS: dict[str, Path] = {}  # the FMU files this worker process wrote, by content hash


def fmu_file(fmu_bytes: bytes) -> Path:
    """The FMU as a file on this machine: written once per content, atomically."""
    digest = hashlib.sha256(fmu_bytes).hexdigest()[:16]
    if digest not in _FMUS:
        path = Path(tempfile.gettempdir()) / f"crane-hil-sweep-{digest}.fmu"
        if not path.exists():
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_bytes(fmu_bytes)
            os.replace(tmp, path)
        _FMUS[digest] = path
    return _FMUS[digest]


def scenario_warnings(scenario: Scenario) -> list[str]:
    """The AFSMC's assumptions the scenario's plant violates (``controller.assumptions``),
    over its payloads and |phi| up to the start's sway or ``OPERATING_SWAY_RAD``."""
    masses = [scenario.payload.mass_kg, *(c.to_kg for c in scenario.payload.changes)]
    phi_max = max(abs(scenario.plant.phi0_rad), OPERATING_SWAY_RAD)
    return assumption_warnings(scenario.controller, scenario.plant.M_kg, masses,
                               scenario.plant.l_m, phi_max)


def _diagnostics(scenario: Scenario, controller) -> dict:
    """The law's diagnostics; the SMC has no w, no theta and no fixed gain on sigma (eq. 12
    divides by G(phi)): only its switching term."""
    a, c = scenario.controller.adaptation, scenario.controller
    if c.kind != "afsmc":
        out = law_diagnostics(controller, {}, math.nan)
        return {**out, "w_rms_n": math.nan}
    return law_diagnostics(controller, {"theta_f": (a.theta_f_min, a.theta_f_max),
                                        "theta_g": (a.theta_g_min, a.theta_g_max)},
                           c.mu_per_s / c.g_lower)


def _run(scenario: Scenario, mode: str, fmu: Path) -> tuple[dict, dict]:
    """(the run's summary, the law's diagnostics)."""
    if mode == "mil":
        if problems := memory_problems(scenario, mil=True):
            raise ConfigError(scenario.name, problems)
        from hil.runs.mil import run_mil

        result = run_mil(scenario, fmu)
        return result.summary, _diagnostics(scenario, result.controller)
    from hil.bus.transport import resolve_bus
    from hil.runs.orchestrator import run_hil

    with tempfile.TemporaryDirectory(prefix="crane-hil-sweep-") as out:
        return run_hil(scenario, resolve_bus("virtual"), "lockstep", Path(out) / "run",
                       record=False).summary, {}


def outcome_of(summary: dict) -> str:
    """completed, or diverged (state beyond the bounds, or a value not finite); a lockstep
    run that did not complete keeps its own outcome."""
    said = summary.get("run", {}).get("outcome", "completed")
    control = summary.get("control", {})
    if said == "completed" and (control.get("diverged") or not control.get("all_finite", True)):
        return "diverged"
    return said


def _metric(value) -> float:
    return math.nan if value is None else float(value)


def error_row(point: dict, error: str, node_id: str = "") -> dict:
    """The row of ``point`` (``hil.sweep.spec.Point`` fields as a dict) before it ran: outcome
    error, ``error`` as given, the metrics NaN."""
    return {"point": point["index"], "key": point["key"], "variant": point["variant"],
           "controller": point["scenario"]["controller"]["kind"], "mode": point["mode"],
           "outcome": "error", "wall_s": math.nan, "run_wall_s": math.nan,
           "worker_node": node_id, "worker_host": socket.gethostname(),
           "worker_pid": os.getpid(),
           **{PARAM_PREFIX + k: float(v) for k, v in point["params"].items()},
           **{METRIC_PREFIX + k: math.nan for k in RESULT_METRICS},
           **{DIAG_PREFIX + k: math.nan for k in RESULT_DIAGNOSTICS}, "error": error,
           "warnings": ""}


def run_point(point: dict, fmu_bytes: bytes, node_id: str = "") -> dict:
    """The row of ``point`` run here."""
    row = error_row(point, "", node_id)
    t0 = time.perf_counter()
    try:
        scenario = load_dataclass(Scenario, point["scenario"], f"point {point['key']}")
        row["warnings"] = "; ".join(scenario_warnings(scenario))
        summary, diagnostics = _run(scenario, point["mode"], fmu_file(fmu_bytes))
    except Exception as exc:  # noqa: BLE001 - a failed point is a row, whatever failed
        text = " ".join(str(exc).split()) or type(exc).__name__
        row["error"] = f"{type(exc).__name__}: {text}"
        row["wall_s"] = time.perf_counter() - t0
        return row
    row["wall_s"] = time.perf_counter() - t0
    row["run_wall_s"] = float(summary["run"]["wall_s"])
    row["outcome"] = outcome_of(summary)
    row.update({METRIC_PREFIX + k: _metric(summary["control"].get(k)) for k in RESULT_METRICS})
    row.update({DIAG_PREFIX + k: _metric(v) for k, v in diagnostics.items()})
    return row
