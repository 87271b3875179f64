"""The schema of a run directory: every table's columns and every file's name, defined once.

A *table* is one row per control cycle with named float columns:

- ``SIGNALS``: ``signals.csv``, what a user reads: the plant's true state at t, the reference,
  the command computed at t and the force the drive applies over [t, t + period);
- ``DRIVE``: the drive node's rows (``drive.arrow``): plant truth, applied force, disturbances,
  payload, statusword and the drive's view of the timing;
- ``RESULTS``: a sweep's ``results.parquet``, one row per point (not per cycle): its fixed
  columns, then ``param.<axis>`` per axis of the sweep and ``metric.<name>`` per
  ``RESULT_METRICS``, the ``control`` section of the point's summary;
- ``CONTROLLER``: the controller node's rows (``controller.arrow``): what it received, the
  reference, the law's internals and the timing; followed by the law's adaptive parameters
  (``CONTROLLER.extended(law.adaptive_names)``).

On the 1 kHz path a node builds each row as a plain tuple in its schema's column order (a
record type would cost a microsecond a row); everything that reads rows reads them by name,
through ``Table``. The order is tested where each row is built.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Schema:
    """The columns of one table, in row order."""

    name: str
    columns: tuple[str, ...]

    def index(self, column: str) -> int:
        return self.columns.index(column)

    def extended(self, extra: Iterable[str]) -> Schema:
        """This schema followed by ``extra`` columns (the law's adaptive parameters)."""
        extra = tuple(extra)
        return self if not extra else Schema(self.name, self.columns + extra)

    def table(self, rows: Sequence[Sequence[float]]) -> Table:
        """Rows (tuples in column order) as a table."""
        array = np.array(rows, dtype=float).reshape(-1, len(self.columns))
        return Table(self, array)

    def from_columns(self, columns: Mapping[str, np.ndarray], n: int) -> Table:
        """A table of ``n`` rows from ``{column: values}``; absent columns are NaN."""
        array = np.full((n, len(self.columns)), np.nan)
        for i, c in enumerate(self.columns):
            if c in columns:
                array[:, i] = columns[c]
        return Table(self, array)


class Table:
    """Rows of one schema: a float array (rows x columns) with columns read by name."""

    __slots__ = ("schema", "array")

    def __init__(self, schema: Schema, array: np.ndarray):
        if array.ndim != 2 or array.shape[1] != len(schema.columns):
            raise ValueError(f"{schema.name}: an array of shape {array.shape} does not hold "
                             f"{len(schema.columns)} columns")
        self.schema = schema
        self.array = array

    @property
    def columns(self) -> tuple[str, ...]:
        return self.schema.columns

    def __getitem__(self, column: str) -> np.ndarray:
        return self.array[:, self.schema.index(column)]

    def __contains__(self, column: str) -> bool:
        return column in self.schema.columns

    def get(self, column: str, default: np.ndarray | None = None) -> np.ndarray | None:
        return self[column] if column in self.schema.columns else default

    def __len__(self) -> int:
        return len(self.array)

    def as_dict(self) -> dict[str, np.ndarray]:
        return {c: self.array[:, i] for i, c in enumerate(self.schema.columns)}

    def where(self, mask: np.ndarray) -> Table:
        """The rows where ``mask`` is true."""
        return Table(self.schema, self.array[mask])


SIGNALS = Schema("signals", (
    "t", "x", "phi", "x_dot", "phi_dot", "x_ref", "force_cmd", "force_applied", "sigma",
    "eta_x", "eta_phi", "payload_mass"))

# seq: the SYNC slot (tick index); dt: the time the plant advanced to reach this row;
# rpdo_on_time: the RPDO of the previous SYNC came in time; own_timer: no SYNC any more,
# the drive steps the crane by itself; wall: the drive's clock at the row.
DRIVE = Schema("drive", (
    "seq", "t", "x", "phi", "x_dot", "phi_dot", "force_applied", "eta_x", "eta_phi",
    "payload_mass", "statusword", "dt", "rpdo_on_time", "own_timer", "wall"))

# x_meas, phi_meas: as received in the frames; *_est: the law's estimates; w, switching: the
# terms of eq. (22); the timing columns in microseconds (sync_lateness_us: the timer woke
# after the tick's due time; sync_sent_us: the SYNC handed to the bus after it, NaN in
# lockstep); stale, missing: TPDO counts of the cycle; wall: the controller's clock when it
# sent the SYNC.
CONTROLLER = Schema("controller", (
    "seq", "t", "x_meas", "phi_meas", "x_ref", "x_ref_dot", "x_ref_ddot", "force_cmd",
    "sigma", "sigma_dot", "x_dot_est", "phi_dot_est", "w", "switching", "statusword",
    "sync_lateness_us", "sync_sent_us", "rtt_us", "compute_us", "slack_us", "stale", "missing",
    "wall"))

# A sweep's results: (column, Arrow type name) of the fixed columns. key: the point's resolved
# scenario hashed (hil.sweep.spec.point_key); outcome: completed, diverged or error (the
# error's one line in error); wall_s: the point in its worker (FMU load, run, summary);
# run_wall_s: the control loop alone (the summary's run.wall_s); worker_*: where it ran.
RESULTS = (("point", "int64"), ("key", "string"), ("variant", "string"),
           ("controller", "string"), ("mode", "string"), ("outcome", "string"),
           ("error", "string"), ("wall_s", "float64"), ("run_wall_s", "float64"),
           ("worker_node", "string"), ("worker_host", "string"), ("worker_pid", "int64"),
           ("warnings", "string"))
PARAM_PREFIX, METRIC_PREFIX, DIAG_PREFIX = "param.", "metric.", "diag."
# What the law did (hil.rundir.metrics.law_diagnostics), of a MIL point; NaN for a lockstep
# one (its controller table stays in its run directory). warnings: the AFSMC's assumptions the
# point's plant violates (controller.assumptions), "; "-joined.
RESULT_DIAGNOSTICS = ("theta_f_at_bound_share", "theta_g_at_bound_share", "w_rms_n",
                      "sigma_term_rms_n", "switching_rms_n")
# A sweep's directory: the results, what the report needs of the sweep file, and each point's
# resolved scenario (points/<key>.yaml, which `crane-hil mil` reruns alone).
SWEEP_RESULTS, SWEEP_MANIFEST, SWEEP_POINTS = "results.parquet", "sweep.json", "points"
# Every figure of a summary's control section (hil.rundir.metrics), as float64 (a flag 0/1).
RESULT_METRICS = (
    "rms_error_m", "final_error_m", "max_abs_error_after_settle_m",
    "max_abs_sway_after_settle_rad", "peak_force_n", "peak_command_n", "chattering_n_per_s",
    "energy_j", "all_finite", "diverged", "covered_s", "last_t_s",
    "peak_force_after_startup_n", "peak_command_after_startup_n",
    "chattering_after_startup_n_per_s", "command_beyond_limit_share",
    "command_beyond_limit_after_startup_share", "settling_time_position_s",
    "settling_time_sway_s", "diverged_at_s")

NODES = ("drive", "controller")
PROCESSES = ("logger", "babbler", *NODES)  # the processes of a HIL run, each with a stderr

# The SI unit of each column that has one (node tables carry it in their files' metadata);
# seq, flags, counts, statusword, sigma and the adaptive parameters have none given here.
UNITS = {
    "t": "s", "wall": "s", "dt": "s", "x": "m", "phi": "rad", "x_dot": "m/s",
    "phi_dot": "rad/s", "force_applied": "N", "eta_x": "N", "eta_phi": "N m",
    "payload_mass": "kg", "x_meas": "m", "phi_meas": "rad", "x_ref": "m", "x_ref_dot": "m/s",
    "x_ref_ddot": "m/s^2", "force_cmd": "N", "sigma_dot": "1/s", "x_dot_est": "m/s",
    "phi_dot_est": "rad/s", "w": "N", "switching": "N", "sync_lateness_us": "us",
    "sync_sent_us": "us", "rtt_us": "us", "compute_us": "us", "slack_us": "us",
}


class RunDir:
    """The files of one run directory; no other module spells out their names.

    ``scenario.yaml`` and ``bus.yaml``: exactly what ran; ``signals.csv`` and
    ``summary.json``: the results; ``frames.blf``: every CAN frame; ``recording.rrd``: the
    Rerun recording of a MIL run (and of a HIL run written before its nodes' files were
    opened together, unmerged); per node ``NODE.arrow`` (its table, ``hil.rundir.stream``),
    ``NODE_events.jsonl``, ``NODE.json`` (counters), ``NODE.rrd`` (its part of a HIL run's
    recording: ``recordings``) and ``NODE.stderr`` (a process's messages). ``NODE.npz`` is the table of run directories
    written before the Arrow files; it is still read.
    ``.lock`` and ``.NODE.lock``: the locks of the processes writing it
    (``hil.rundir.prepare``).
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    @property
    def signals(self) -> Path:
        return self.path / "signals.csv"

    @property
    def summary(self) -> Path:
        return self.path / "summary.json"

    @property
    def frames(self) -> Path:
        return self.path / "frames.blf"

    @property
    def recording(self) -> Path:
        return self.path / "recording.rrd"

    @property
    def scenario(self) -> Path:
        return self.path / "scenario.yaml"

    @property
    def bus(self) -> Path:
        return self.path / "bus.yaml"

    @property
    def report(self) -> Path:
        return self.path / "report"

    def node_table(self, node: str) -> Path:
        return self.path / f"{node}.arrow"

    def legacy_node_table(self, node: str) -> Path:
        return self.path / f"{node}.npz"

    def node_events(self, node: str) -> Path:
        return self.path / f"{node}_events.jsonl"

    def node_counters(self, node: str) -> Path:
        return self.path / f"{node}.json"

    def node_recording(self, node: str) -> Path:
        return self.path / f"{node}.rrd"

    def recordings(self) -> list[Path]:
        """The files of the run's Rerun recording, to be opened together: ``recording.rrd``
        where it exists (a MIL run, or a HIL run whose files were merged), else the nodes'
        ``NODE.rrd`` that hold data (one recording id; merging them would hold the whole
        recording in memory at the end of the run)."""
        if self.recording.is_file():
            return [self.recording]
        return [p for p in map(self.node_recording, NODES) if p.is_file() and p.stat().st_size]

    def stderr(self, process: str) -> Path:
        return self.path / f"{process}.stderr"

    @property
    def lock(self) -> Path:
        return self.path / ".lock"

    def node_lock(self, node: str) -> Path:
        return self.path / f".{node}.lock"

    def node_results(self, node: str) -> list[Path]:
        """What a node writes (run alone, it replaces only these), with what a killed one may
        leave of its counters (``space.py``: the room held for them, a write not renamed)."""
        counters = self.node_counters(node)
        return [self.node_table(node), self.legacy_node_table(node), self.node_events(node),
                counters, self.node_recording(node), *_leftovers(counters)]

    def results(self) -> list[Path]:
        """What one run writes and a new run into the same directory must not inherit: every
        file a run of either kind (MIL or HIL) writes, nothing else."""
        per_node = [p for n in NODES for p in self.node_results(n)]
        return [*per_node, *(self.stderr(p) for p in PROCESSES), self.signals, self.summary,
                self.recording, self.frames, self.scenario, self.bus,
                self.path / ".results.reserve", *_leftovers(self.signals),
                *_leftovers(self.summary)]


def _leftovers(path: Path) -> list[Path]:
    """The hidden files a process killed while it wrote ``path`` leaves (``space.py``)."""
    return [path.with_name(f".{path.name}.reserve"), path.with_name(f".{path.name}.tmp")]
