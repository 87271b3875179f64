"""Rerun recording of every cycle, without disturbing the loop.

One ``rr.log`` call costs 24-32 us here, so the loop never calls Rerun: it copies each
cycle's numbers into a shared-memory ring, and a recorder process sends them in blocks with
``rr.send_columns`` (hil/recorder.py). This module holds what is recorded (the layouts), how
a block is sent, the default blueprint, merging, reading back, and the viewer.

Both processes of a HIL run use the same application id and recording id and write their own
file (``drive.rrd``, ``controller.rrd``); the orchestrator merges them with ``rerun rrd merge``
into ``recording.rrd``. A file of a process killed with SIGKILL has no footer: merging with
``--continue-on-error`` reads it up to where the data stopped (``merge_recordings``).

Timelines: ``sim_time`` (s), ``cycle`` (SYNC slot), ``wall_time`` (s since the node started).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np

APP_ID = "crane-hil"
ROOT = Path(__file__).resolve().parents[1]

# (entity path, columns of the node's row) -- one Scalars entity each; several columns make
# one multi-scalar entity (theta_f, theta_g). Column names are those of DRIVE_COLUMNS and
# MASTER_COLUMNS (+ theta_f_0..11, theta_g_0..11); "*1e6" scales seconds to microseconds.
DRIVE_LAYOUT = (
    ("plant/x", ["x"]), ("plant/phi", ["phi"]), ("plant/x_dot", ["x_dot"]),
    ("plant/phi_dot", ["phi_dot"]), ("plant/eta_x", ["eta_x"]), ("plant/eta_phi", ["eta_phi"]),
    ("plant/payload_mass", ["payload_mass"]), ("drive/force_applied", ["force_applied"]),
    ("drive/statusword", ["statusword"]), ("drive/rpdo_on_time", ["rpdo_on_time"]),
    ("drive/own_timer", ["own_timer"]), ("timing/drive/sync_period_us", ["dt*1e6"]),
)
THETAS = [f"theta_f_{i}" for i in range(12)] + [f"theta_g_{i}" for i in range(12)]
MASTER_LAYOUT = (
    ("controller/received/x", ["x_meas"]), ("controller/received/phi", ["phi_meas"]),
    ("reference/x_ref", ["x_ref"]), ("reference/x_ref_dot", ["x_ref_dot"]),
    ("reference/x_ref_ddot", ["x_ref_ddot"]),
    ("controller/estimate/x_dot", ["x_dot_est"]), ("controller/estimate/phi_dot", ["phi_dot_est"]),
    ("controller/sigma", ["sigma"]), ("controller/estimate/sigma_dot", ["sigma_dot"]),
    ("controller/force_cmd", ["force_cmd"]), ("controller/w", ["w"]),
    ("controller/switching", ["switching"]),
    ("controller/theta_f", THETAS[:12]), ("controller/theta_g", THETAS[12:]),
    ("controller/statusword_received", ["statusword"]),
    ("timing/controller/sync_lateness_us", ["sync_lateness_us"]),
    ("timing/controller/rtt_us", ["rtt_us"]), ("timing/controller/compute_us", ["compute_us"]),
    ("timing/controller/slack_us", ["slack_us"]), ("timing/controller/stale", ["stale"]),
    ("timing/controller/missing", ["missing"]),
)


def _resolve(layout, columns: tuple[str, ...]) -> list[tuple[str, list[int], float]]:
    out = []
    for entity, names in layout:
        scale = 1.0
        idx = []
        for n in names:
            if "*" in n:
                n, factor = n.split("*")
                scale = float(factor)
            idx.append(columns.index(n))
        out.append((entity, idx, scale))
    return out


def warm_up() -> None:
    """The first Rerun call of a process takes ~0.2 s (lazy imports): pay it before the loop,
    on a throwaway stream."""
    import rerun as rr

    rec = rr.RecordingStream(APP_ID + "-warmup", send_properties=False)
    rec.send_columns("warmup", indexes=[rr.TimeColumn("cycle", sequence=[0])],
                     columns=rr.Scalars.columns(scalars=[0.0]))
    rec.log("warmup_text", rr.TextLog("warm-up"))
    del rec


def send_block(rec, resolved, block: np.ndarray, t_col: int, seq_col: int,
               wall_col: int | None, wall0: float) -> None:
    """One ``send_columns`` per entity for the rows of ``block``."""
    import rerun as rr

    indexes = [rr.TimeColumn("sim_time", duration=block[:, t_col]),
               rr.TimeColumn("cycle", sequence=block[:, seq_col].astype(np.int64))]
    if wall_col is not None:
        indexes.append(rr.TimeColumn("wall_time", duration=block[:, wall_col] - wall0))
    for entity, idx, scale in resolved:
        values = block[:, idx] if len(idx) > 1 else block[:, idx[0]]
        if scale != 1.0:
            values = values * scale
        rec.send_columns(entity, indexes=indexes, columns=rr.Scalars.columns(scalars=values))


# -- the rerun CLI, for the project's own invocations ------------------------------------
def rerun_env() -> dict[str, str]:
    """Environment for the project's ``rerun`` invocations: analytics disabled (with
    ``rerun analytics disable``) in a config directory of the bench's own, so the user's own
    Rerun config is not touched and nobody has to set CI."""
    home = ROOT / ".cache" / "rerun-home"
    env = dict(os.environ)
    env.update(XDG_CONFIG_HOME=str(home / "config"), XDG_DATA_HOME=str(home / "data"))
    cfg = home / "config" / "rerun" / "analytics.json"
    try:
        disabled = json.loads(cfg.read_text()).get("analytics_enabled") is False
    except (OSError, ValueError):
        disabled = False
    if not disabled:
        subprocess.run([rerun_cli(), "analytics", "disable"], env=env, capture_output=True,
                       check=True, timeout=60)
    return env


def rerun_cli() -> str:
    exe = shutil.which("rerun") or str(Path(os.sys.executable).with_name("rerun"))
    return exe


def merge_recordings(inputs: list[Path], out: Path) -> Path:
    """``rerun rrd merge --continue-on-error``: also repairs files without footer."""
    paths = [str(p) for p in inputs if p.exists() and p.stat().st_size > 0]
    if not paths:
        raise FileNotFoundError("no recording to merge")
    subprocess.run([rerun_cli(), "rrd", "merge", "--continue-on-error", *paths, "-o",
                    str(out)], check=True, capture_output=True, env=rerun_env(), timeout=120)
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


def write_mil_recording(path: Path, recording_id: str, signals: np.ndarray,
                        signal_columns: tuple[str, ...], ctrl_rows: np.ndarray,
                        ctrl_columns: tuple[str, ...], period_s: float) -> None:
    """A MIL run's recording, from its arrays after the run (no loop to disturb)."""
    import rerun as rr

    from hil.drive import DRIVE_COLUMNS

    warm_up()
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    rec.save(str(path), default_blueprint=default_blueprint())
    n = len(signals)
    col = {c: signals[:, i] for i, c in enumerate(signal_columns)}
    drive = np.zeros((n, len(DRIVE_COLUMNS)))
    for i, c in enumerate(DRIVE_COLUMNS):
        if c in col:
            drive[:, i] = col[c]
    drive[:, DRIVE_COLUMNS.index("seq")] = np.arange(n)
    drive[:, DRIVE_COLUMNS.index("statusword")] = 0x0237  # operation enabled throughout
    drive[:, DRIVE_COLUMNS.index("dt")] = period_s
    drive[:, DRIVE_COLUMNS.index("rpdo_on_time")] = 1.0
    send_block(rec, _resolve(DRIVE_LAYOUT, DRIVE_COLUMNS), drive, 1, 0, None, 0.0)
    layout = [e for e in MASTER_LAYOUT if not e[0].startswith("timing/")
              and all(c in ctrl_columns for c in e[1])]
    send_block(rec, _resolve(layout, ctrl_columns), ctrl_rows, ctrl_columns.index("t"),
               ctrl_columns.index("seq"), None, 0.0)
    rec.flush()
    rec.disconnect()


def read_recording(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """A recording read back with rerun-sdk's own reader: {entity: {"cycle", "sim_time",
    "values"}} for the scalar entities (values: n x k), {"text": [...]} for the text logs."""
    import rerun.chunk as rrc

    parts: dict[str, list] = {}
    for chunk in rrc.RrdReader(str(path)).store().stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        entity = str(chunk.entity_path)
        if "Scalars:scalars" in names:
            values = [np.asarray(v, dtype=float) for v in
                      batch.column("Scalars:scalars").to_pylist()]
            cycle = np.asarray(batch.column("cycle").to_pylist()) if "cycle" in names else None
            sim = (batch.column("sim_time").cast("int64").to_numpy() * 1e-9
                   if "sim_time" in names else None)
            parts.setdefault(entity, []).append((cycle, sim, values))
        elif "TextLog:text" in names:
            texts = [t[0] if isinstance(t, list) else t
                     for t in batch.column("TextLog:text").to_pylist()]
            parts.setdefault(entity, []).append((None, None, texts))
    out: dict[str, dict[str, np.ndarray]] = {}
    for entity, chunks in parts.items():
        if chunks[0][0] is None and chunks[0][1] is None and isinstance(chunks[0][2][0], str):
            out[entity] = {"text": [t for _, _, texts in chunks for t in texts]}
            continue
        cycle = np.concatenate([c for c, _, _ in chunks])
        order = np.argsort(cycle, kind="stable")
        values = np.array([v for _, _, vs in chunks for v in vs])[order]
        sim = np.concatenate([s for _, s, _ in chunks])[order]
        out[entity] = {"cycle": cycle[order], "sim_time": sim, "values": values}
    return out


def view(run_dir: Path, web: bool, web_port: int = 9090, grpc_port: int = 9876) -> int:
    """Opens DIR/recording.rrd in the Rerun viewer: native where a display exists, else (or
    with ``web``) the web viewer served on 127.0.0.1 only (Rerun's default is every
    interface). Blocks until Ctrl-C.

    The web viewer page shows the recording only when told where the gRPC server is
    (``?url=rerun+http://127.0.0.1:GRPC/proxy``; without it, Rerun's welcome page): the
    printed address carries it. Rerun's own address says ``localhost``, which fails in a
    browser that only lets 127.0.0.1 through (tests/test_viewer_browser.py). Without a
    display, ``--serve-web`` instead of ``--web-viewer``: Rerun would otherwise run
    xdg-open, i.e. whatever browser is installed (a text browser, or Chromium as root)."""
    from urllib.parse import quote

    path = Path(run_dir) / "recording.rrd"
    if not path.exists():
        from hil.errors import CraneHilError

        raise CraneHilError(f"{path} does not exist (run `crane-hil run` or `crane-hil mil` "
                            "with --out pointing there first)")
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    cmd = [rerun_cli(), str(path)]
    if web or not has_display:
        cmd += ["--web-viewer" if has_display else "--serve-web", "--bind", "127.0.0.1",
                "--web-viewer-port", str(web_port), "--port", str(grpc_port)]
        source = quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
        print(f"web viewer: http://127.0.0.1:{web_port}/?url={source}\n"
              f"  (serving {path}, gRPC on 127.0.0.1:{grpc_port}; Ctrl-C to stop)", flush=True)
    # `rerun` is a Python wrapper around the real binary. Both stay in our process group, so
    # Ctrl-C (SIGINT to the group) or a kill of the group stops the binary as well.
    proc = subprocess.Popen(cmd, env=rerun_env())
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        proc.wait()
        return 0
