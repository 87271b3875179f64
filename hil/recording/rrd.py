"""Rerun files: sending blocks of rows, the recording of a finished run, reading a recording
back, and the ``rerun`` command line.

One ``rr.log`` call costs 24-32 us here, so a node's loop never calls Rerun: it copies each
cycle's numbers into a shared-memory ring, and a recorder process sends them in blocks with
``rr.send_columns`` (``recorder.py``). Both processes of a HIL run use the same application
id and recording id and write their own file (``drive.rrd``, ``controller.rrd``). They are
not merged: the viewer opens both files as one recording (Rerun joins the files of one
recording id), and ``read_recording`` reads them together. A merge (``rerun rrd merge``)
grew with the recording (its process: 170 MB after a 1-minute run at 1 kHz) and kept a
second copy on disk.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from hil.errors import RecordingError
from hil.paths import CACHE
from hil.recording.layout import APP_ID, LATENESS_COLUMN, LAYOUTS, default_blueprint, \
    log_lateness_histogram, resolve
from hil.rundir.schema import Table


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


def write_recording(path: Path, recording_id: str, tables: dict[str, Table]) -> Path:
    """The recording of a finished run from its tables ({node: table}, e.g. a MIL run's):
    every entity of the node's layout whose columns the table has and that holds data."""
    import rerun as rr

    warm_up()
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    rec.save(str(path), default_blueprint=default_blueprint())
    for node, table in tables.items():
        columns = tuple(c for c in table.columns if np.isfinite(table[c]).any())
        block = table.array
        resolved = resolve(LAYOUTS[node], columns)
        resolved = [(e, [table.columns.index(columns[i]) for i in idx], s)
                    for e, idx, s in resolved]
        wall = table.columns.index("wall") if "wall" in columns else None
        send_block(rec, resolved, block, table.columns.index("t"), table.columns.index("seq"),
                   wall, block[0, wall] if wall is not None and len(block) else 0.0)
        if LATENESS_COLUMN in columns:
            log_lateness_histogram(rec, table[LATENESS_COLUMN])
    rec.flush()
    rec.disconnect()
    return path


# -- the rerun CLI, for the project's own invocations ------------------------------------
def rerun_env() -> dict[str, str]:
    """Environment for the project's ``rerun`` invocations: analytics disabled (with
    ``rerun analytics disable``) in a config directory of the bench's own, so the user's own
    Rerun config is not touched and nobody has to set CI."""
    home = CACHE / "rerun-home"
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


def recording_labels(paths: str | Path | list[Path]) -> dict[str, str]:
    """Entity -> the series name a recording gives it (static ``SeriesLines``): the plant's
    entities carry the bench's role and the FMU's own variable, ``x (FMU: pos)``."""
    import rerun.chunk as rrc

    files = [paths] if isinstance(paths, str | Path) else list(paths)
    out = {}
    for chunk in (c for f in files for c in rrc.RrdReader(str(f)).store().stream()):
        batch = chunk.to_record_batch()
        if chunk.is_static and "SeriesLines:names" in batch.schema.names:
            names = batch.column("SeriesLines:names").to_pylist()[-1]
            out[str(chunk.entity_path).lstrip("/")] = names[0] if names else ""
    return out


def read_recording(paths: str | Path | list[Path]) -> dict[str, dict[str, np.ndarray]]:
    """A recording read back with rerun-sdk's own reader, from one file or from all the files
    of a run (``RunDir.recordings()``; ``RrdReader`` reads one file each): {entity: {"cycle",
    "sim_time", "values"}} for the scalar entities (values: n x k, in cycle order),
    {"text": [...]} for the text logs."""
    import rerun.chunk as rrc

    files = [paths] if isinstance(paths, str | Path) else list(paths)
    if not files:
        raise RecordingError("no recording file to read")
    parts: dict[str, list] = {}
    for chunk in (c for f in files for c in rrc.RrdReader(str(f)).store().stream()):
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


