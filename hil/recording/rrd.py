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

Each node's signals are the series of one entity (``layout.NodeSeries``: 16 MB a minute
at 1 kHz against 60 with an entity per signal); ``read_recording`` gives them back by
signal, as recordings with an entity per signal are read too.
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
from hil.recording.layout import APP_ID, LATENESS_COLUMN, SERIES_SIGNALS, NodeSeries, \
    default_blueprint, log_lateness_histogram, node_series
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


def log_series(rec, series: NodeSeries) -> None:
    """The names of a node entity's series and the signal of each (static: once, before any
    row)."""
    import rerun as rr

    rec.log(series.path, rr.SeriesLines(names=list(series.names)),
            rr.AnyValues(**{SERIES_SIGNALS: list(series.signals)}), static=True)


def send_block(rec, series: NodeSeries, block: np.ndarray, t_col: int, seq_col: int,
               wall_col: int | None, wall0: float) -> None:
    """One ``send_columns`` of the node's entity for the rows of ``block``."""
    import rerun as rr

    indexes = [rr.TimeColumn("sim_time", duration=block[:, t_col]),
               rr.TimeColumn("cycle", sequence=block[:, seq_col].astype(np.int64))]
    if wall_col is not None:
        indexes.append(rr.TimeColumn("wall_time", duration=block[:, wall_col] - wall0))
    rec.send_columns(series.path, indexes=indexes,
                     columns=rr.Scalars.columns(scalars=series.values(block)))


def write_recording(path: Path, recording_id: str, tables: dict[str, Table]) -> Path:
    """The recording of a finished run from its tables ({node: table}, e.g. a MIL run's):
    every signal of the node's layout whose columns the table has and that holds data."""
    import rerun as rr

    warm_up()
    series = {}
    for node, table in tables.items():
        present = node_series(node, tuple(c if np.isfinite(table[c]).any() else ""
                                          for c in table.columns))
        if present.columns:
            series[node] = present
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    rec.save(str(path), default_blueprint=default_blueprint(series))
    for node, table in tables.items():
        block = table.array
        wall = (table.columns.index("wall") if "wall" in table.columns
                and np.isfinite(table["wall"]).any() else None)
        if node in series:
            log_series(rec, series[node])
            send_block(rec, series[node], block, table.columns.index("t"),
                       table.columns.index("seq"), wall,
                       block[0, wall] if wall is not None and len(block) else 0.0)
        if LATENESS_COLUMN in table.columns and np.isfinite(table[LATENESS_COLUMN]).any():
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


def _chunks(paths: str | Path | list[Path]):
    import rerun.chunk as rrc

    files = [paths] if isinstance(paths, str | Path) else list(paths)
    if not files:
        raise RecordingError("no recording file to read")
    return (c for f in files for c in rrc.RrdReader(str(f)).store().stream())


def recording_labels(paths: str | Path | list[Path]) -> dict[str, str]:
    """Signal -> the series name a recording gives it (static ``SeriesLines``): the plant's
    signals carry the bench's role and the FMU's own variable, ``x (FMU: pos)``."""
    out = {}
    for chunk in _chunks(paths):
        batch = chunk.to_record_batch()
        if not chunk.is_static or "SeriesLines:names" not in batch.schema.names:
            continue
        names = batch.column("SeriesLines:names").to_pylist()[-1] or []
        if SERIES_SIGNALS in batch.schema.names:  # a node's entity: one name per series
            for signal, name in zip(batch.column(SERIES_SIGNALS).to_pylist()[-1], names):
                out.setdefault(signal, name)
        else:  # an entity per signal (recordings made before the node entities)
            out[str(chunk.entity_path).lstrip("/")] = names[0] if names else ""
    return out


def _matrix(column) -> np.ndarray:
    """A ``Scalars`` column (a list of k values a row) as rows x k."""
    flat = np.asarray(column.flatten(), dtype=float)
    return flat.reshape(len(column), -1) if len(column) else flat.reshape(0, 1)


def read_recording(paths: str | Path | list[Path]) -> dict[str, dict[str, np.ndarray]]:
    """A recording read back with rerun-sdk's own reader, from one file or from all the files
    of a run (``RunDir.recordings()``; ``RrdReader`` reads one file each): {signal: {"cycle",
    "sim_time", "values"}} for the scalar signals (values: n x k, in cycle order; a node's
    entity split into its signals), {"text": [...]} for the text logs."""
    parts: dict[str, list] = {}
    texts: dict[str, list[str]] = {}
    signals: dict[str, list[str]] = {}
    for chunk in _chunks(paths):
        batch = chunk.to_record_batch()
        names = batch.schema.names
        entity = str(chunk.entity_path)
        if chunk.is_static:
            if SERIES_SIGNALS in names:
                signals[entity] = batch.column(SERIES_SIGNALS).to_pylist()[-1]
        elif "Scalars:scalars" in names:
            cycle = np.asarray(batch.column("cycle").to_numpy(), dtype=np.int64)
            sim = (batch.column("sim_time").cast("int64").to_numpy() * 1e-9
                   if "sim_time" in names else np.full(len(cycle), np.nan))
            parts.setdefault(entity, []).append((cycle, sim, _matrix(
                batch.column("Scalars:scalars"))))
        elif "TextLog:text" in names:
            texts.setdefault(entity, []).extend(
                t[0] if isinstance(t, list) else t
                for t in batch.column("TextLog:text").to_pylist())
    out: dict[str, dict] = {entity: {"text": t} for entity, t in texts.items()}
    for entity, chunks in parts.items():
        cycle = np.concatenate([c for c, _, _ in chunks])
        order = np.argsort(cycle, kind="stable")
        values = np.concatenate([v for _, _, v in chunks])[order]
        sim = np.concatenate([s for _, s, _ in chunks])[order]
        of = np.array(signals.get(entity, [entity.lstrip("/")] * values.shape[1]))
        for signal in dict.fromkeys(of):
            out["/" + signal] = {"cycle": cycle[order], "sim_time": sim,
                                 "values": values[:, of == signal]}
    return out
