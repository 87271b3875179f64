"""What a recording holds: which columns of a node's table go to which series of the node's
Rerun entity, the timelines, and the default blueprint the viewer opens on.

A layout is a tuple of (signal path, column names); several columns make one multi-series
signal; a name ending in ``*`` stands for every column with that prefix, in table order (the
law's adaptive parameters ``theta_f_0``, ``theta_f_1``, ...); ``name*1e6`` scales a column
(seconds to microseconds). A signal whose columns a table does not have is left out (an SMC
run has no adaptive parameters).

Each node's signals are the series of *one* ``Scalars`` entity, the node's name (``/drive``,
``/controller``), not one entity each: every entity's rows carry their own row id and
timelines (40 bytes a row before compression against 8 for a value), so 33 entities made
60 MB a minute at 1 kHz and one per node 16 (``NodeSeries``). Each series is named by its
signal path (``plant/x``, ``controller/theta_f[3]``), a static ``SERIES_SIGNALS`` component
beside the names says which signal each series belongs to (``rrd.read_recording`` splits a
node's entity back into its signals by it), and the blueprint shows in each view only the
series of its signals (a ``visible_series`` override per node entity).

Timelines: ``sim_time`` (s), ``cycle`` (SYNC slot), ``wall_time`` (s since the node started).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hil.rundir.schema import CONTROLLER, DRIVE

APP_ID = "crane-hil"

# Columns of hil.rundir.schema.DRIVE and CONTROLLER.
DRIVE_LAYOUT = (
    ("plant/x", ["x"]), ("plant/phi", ["phi"]), ("plant/x_dot", ["x_dot"]),
    ("plant/phi_dot", ["phi_dot"]), ("plant/eta_x", ["eta_x"]), ("plant/eta_phi", ["eta_phi"]),
    ("plant/payload_mass", ["payload_mass"]), ("drive/force_applied", ["force_applied"]),
    ("drive/statusword", ["statusword"]), ("drive/rpdo_on_time", ["rpdo_on_time"]),
    ("drive/own_timer", ["own_timer"]), ("timing/drive/sync_period_us", ["dt*1e6"]),
)
CONTROLLER_LAYOUT = (
    ("controller/received/x", ["x_meas"]), ("controller/received/phi", ["phi_meas"]),
    ("reference/x_ref", ["x_ref"]), ("reference/x_ref_dot", ["x_ref_dot"]),
    ("reference/x_ref_ddot", ["x_ref_ddot"]),
    ("controller/estimate/x_dot", ["x_dot_est"]), ("controller/estimate/phi_dot", ["phi_dot_est"]),
    ("controller/sigma", ["sigma"]), ("controller/estimate/sigma_dot", ["sigma_dot"]),
    ("controller/force_cmd", ["force_cmd"]), ("controller/w", ["w"]),
    ("controller/switching", ["switching"]),
    ("controller/theta_f", ["theta_f_*"]), ("controller/theta_g", ["theta_g_*"]),
    ("controller/statusword_received", ["statusword"]),
    ("timing/controller/sync_lateness_us", ["sync_lateness_us"]),
    ("timing/controller/sync_sent_us", ["sync_sent_us"]),
    ("timing/controller/rtt_us", ["rtt_us"]), ("timing/controller/compute_us", ["compute_us"]),
    ("timing/controller/slack_us", ["slack_us"]), ("timing/controller/stale", ["stale"]),
    ("timing/controller/missing", ["missing"]),
)
LAYOUTS = {"drive": DRIVE_LAYOUT, "controller": CONTROLLER_LAYOUT}


def plant_labels(fmu_names: dict[str, str]) -> dict[str, str]:
    """``plant/ROLE`` -> ``ROLE (FMU: NAME)``: the series name of each plant entity, the
    bench's role beside the FMU's own variable (``hil.plant.roles.fmu_names``)."""
    labels = {f"plant/{role}": f"{role} (FMU: {name})" for role, name in fmu_names.items()
              if any(entity == f"plant/{role}" for entity, _ in DRIVE_LAYOUT)}
    if "force" in fmu_names:  # the force the drive applies is the FMU's force input
        labels["drive/force_applied"] = f"force_applied (FMU: {fmu_names['force']})"
    return labels
LATENESS_COLUMN = "sync_lateness_us"  # of the controller: a histogram at the end
SERIES_SIGNALS = "series_signals"  # static on a node's entity: the signal of each series
# The columns a node's table has when the blueprint is made by another node's recorder (the
# controller's file holds the blueprint; the drive's table is always DRIVE's).
SCHEMA_COLUMNS = {"drive": DRIVE.columns, "controller": CONTROLLER.columns}


def resolve(layout, columns: tuple[str, ...]) -> list[tuple[str, list[int], float]]:
    """(entity, column indices, scale) of every entity whose columns ``columns`` has."""
    out = []
    for entity, names in layout:
        scale, idx = 1.0, []
        for n in names:
            if "*" in n and not n.endswith("*"):
                n, factor = n.split("*")
                scale = float(factor)
            if n.endswith("*"):
                idx += [i for i, c in enumerate(columns) if c.startswith(n[:-1])]
            elif n in columns:
                idx.append(columns.index(n))
            else:
                idx = []
                break
        if idx:
            out.append((entity, idx, scale))
    return out


@dataclass(frozen=True)
class NodeSeries:
    """A node's entity in a recording: per series, the table column it takes (``columns``),
    its scale, the signal it belongs to and its name (layout order)."""

    path: str
    columns: tuple[int, ...]
    scales: np.ndarray
    signals: tuple[str, ...]
    names: tuple[str, ...]

    def values(self, block: np.ndarray) -> np.ndarray:
        """The rows of ``block`` (rows x table columns) as this entity's series."""
        return block[:, self.columns] * self.scales

    def visible(self, shown: set[str]) -> list[bool]:
        return [s in shown for s in self.signals]


def node_series(node: str, columns: tuple[str, ...],
                labels: dict[str, str] | None = None) -> NodeSeries:
    """The series of ``node``'s entity for a table of ``columns``; ``labels``: signal -> the
    name its series shows (a plant FMU's own variable beside the bench's role)."""
    cols, scales, signals, names = [], [], [], []
    for signal, idx, scale in resolve(LAYOUTS[node], columns):
        for k, i in enumerate(idx):
            cols.append(i)
            scales.append(scale)
            signals.append(signal)
            names.append((labels or {}).get(signal, signal) if len(idx) == 1
                         else f"{signal}[{k}]")
    return NodeSeries(node, tuple(cols), np.array(scales), tuple(signals), tuple(names))


def blueprint_series(node: str, columns: tuple[str, ...]) -> dict[str, NodeSeries]:
    """Every node's series as the blueprint needs them, from the recorder of ``node``: its own
    from its table's ``columns``, the others' from their schema."""
    return {n: node_series(n, columns if n == node else SCHEMA_COLUMNS[n]) for n in LAYOUTS}


def _view(name: str, shown: set[str], series: dict[str, NodeSeries]):
    """A time-series view of the ``shown`` signals: the node entities holding them, each with
    only those series visible."""
    import rerun as rr
    import rerun.blueprint as rrb

    nodes = [s for s in series.values() if any(sig in shown for sig in s.signals)]
    if not nodes:  # a run without them (an SMC run has no adaptive parameters): empty
        return rrb.TimeSeriesView(name=name, origin="/", contents=sorted(shown))
    return rrb.TimeSeriesView(
        name=name, origin="/", contents=[f"/{s.path}" for s in nodes],
        overrides={f"/{s.path}": rr.SeriesLines.from_fields(visible_series=s.visible(shown))
                   for s in nodes})


def default_blueprint(series: dict[str, NodeSeries]):
    """The viewer opens on: position with reference, sway, force, sigma, adaptive
    parameters, timing over time, a histogram of SYNC lateness, and the event log.
    ``series``: each node's entity (``blueprint_series``)."""
    import rerun.blueprint as rrb

    def ts(name, contents):
        return _view(name, set(contents), series)

    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                ts("Trolley position x and reference [m]", ["plant/x", "reference/x_ref"]),
                ts("Sway angle phi [rad]", ["plant/phi"]),
                ts("Force [N]", ["drive/force_applied", "controller/force_cmd"]),
            ),
            rrb.Horizontal(
                ts("Sliding variable sigma", ["controller/sigma"]),
                ts("Adaptive parameters theta_f, theta_g",
                   ["controller/theta_f", "controller/theta_g"]),
                ts("Timing [us]", ["timing/controller/sync_lateness_us",
                                   "timing/controller/sync_sent_us",
                                   "timing/controller/rtt_us", "timing/controller/compute_us"]),
                rrb.BarChartView(name="SYNC lateness histogram (1 us bins)",
                                 origin="/timing/controller/sync_lateness_histogram"),
            ),
            rrb.TextLogView(name="Events", origin="/events"),
            row_shares=[3, 3, 1],
        ),
        collapse_panels=True,
    )


def log_lateness_histogram(rec, lateness_us: np.ndarray) -> None:
    """A static bar chart of SYNC lateness, 1 us bins up to the p99.9 (the rest in the last)."""
    import rerun as rr

    v = lateness_us[np.isfinite(lateness_us)]
    if len(v) == 0:
        return
    top = max(1, int(np.ceil(np.percentile(v, 99.9))))
    counts = np.bincount(np.clip(v, 0, top).astype(int), minlength=top + 1)
    rec.log("timing/controller/sync_lateness_histogram", rr.BarChart(counts), static=True)


