"""What a recording holds: which columns of a node's table go to which Rerun entity, the
timelines, and the default blueprint the viewer opens on.

A layout is a tuple of (entity path, column names): one ``Scalars`` entity each; several
columns make one multi-scalar entity; a name ending in ``*`` stands for every column with
that prefix, in table order (the law's adaptive parameters ``theta_f_0``, ``theta_f_1``, ...);
``name*1e6`` scales a column (seconds to microseconds). An entity whose columns a table does
not have is left out (an SMC run has no adaptive parameters).

Timelines: ``sim_time`` (s), ``cycle`` (SYNC slot), ``wall_time`` (s since the node started).
"""

from __future__ import annotations

import numpy as np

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


def default_blueprint():
    """The viewer opens on: position with reference, sway, force, sigma, adaptive
    parameters, timing over time, a histogram of SYNC lateness, and the event log."""
    import rerun.blueprint as rrb

    ts = rrb.TimeSeriesView
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                ts(name="Trolley position x and reference [m]", origin="/",
                   contents=["/plant/x", "/reference/x_ref"]),
                ts(name="Sway angle phi [rad]", origin="/", contents=["/plant/phi"]),
                ts(name="Force [N]", origin="/",
                   contents=["/drive/force_applied", "/controller/force_cmd"]),
            ),
            rrb.Horizontal(
                ts(name="Sliding variable sigma", origin="/", contents=["/controller/sigma"]),
                ts(name="Adaptive parameters theta_f, theta_g", origin="/",
                   contents=["/controller/theta_f", "/controller/theta_g"]),
                ts(name="Timing [us]", origin="/",
                   contents=["/timing/controller/sync_lateness_us", "/timing/controller/rtt_us",
                             "/timing/controller/compute_us"]),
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


