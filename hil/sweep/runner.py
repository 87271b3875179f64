"""``crane-hil sweep``: a sweep's points on Ray, into ``DIR/results.parquet``.

The driver writes ``sweep.json`` (what the report needs) and ``points/<key>.yaml`` (each
point's resolved scenario: ``crane-hil mil DIR/points/<key>.yaml --out RUN`` reruns it alone),
keeps rows already done by an earlier run of the sweep (same key, an outcome other than
error), and runs the rest with at most ``workers`` in flight. A worker whose point ends is
given the next one before the driver reads the row and writes the table, so the table's write
is not in the workers' path. Each finished row is kept; the table is rewritten at most once a
second and at the end, also when Ctrl-C ends the sweep, and no more often than keeps its
writes within ``FLUSH_SHARE`` of the driver's time (a write costs more as the table grows: a
rewrite every second of a table of thousands of rows would take the driver a core's share a
2-core machine's workers need).
"""

from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from hil.config.loader import dump_yaml, load_dataclass
from hil.config.scenario import Scenario
from hil.rundir.schema import SWEEP_MANIFEST, SWEEP_POINTS, SWEEP_RESULTS
from hil.sweep.cluster import Session, point_task, ray_session
from hil.sweep.point import error_row
from hil.sweep.results import arrow_schema, read_results, write_results
from hil.sweep.spec import Point, Sweep

FLUSH_EVERY_S = 1.0
FLUSH_SHARE = 0.02  # of the driver's wall time at most spent writing the table
STOP_POLL_S = 0.1  # the driver's wait for a row is cut so often to look at ``stop``


@dataclass
class SweepRun:
    """What a sweep run did: rows run now, kept from before, failed (error) and the nodes."""

    out: Path
    ran: int
    kept: int
    errors: int
    nodes: int
    wall_s: float
    interrupted: bool = False
    points_wall_s: float = 0.0  # the first point's submission to the table's last write


class Progress:
    """A one-line progress bar with the ETA, on stderr (a terminal, or ``enabled``)."""

    def __init__(self, label: str, total: int, enabled: bool | None = None, width: int = 30):
        self.label, self.total, self.width = label, total, width
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.t0 = time.perf_counter()

    def __call__(self, done: int, errors: int) -> None:
        if not self.enabled or self.total <= 0:
            return
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / done * (self.total - done) if done else float("nan")
        bar = "#" * int(done / self.total * self.width)
        sys.stderr.write(f"\r{self.label} [{bar:<{self.width}}] {done}/{self.total} points, "
                         f"{errors} failed, {elapsed:.1f} s, ETA {eta:.1f} s ")
        if done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _write_points(out: Path, sweep: Sweep) -> None:
    folder = out / SWEEP_POINTS
    folder.mkdir(parents=True, exist_ok=True)
    for p in sweep.points:
        path = folder / f"{p.key}.yaml"
        if not path.exists():
            dump_yaml(load_dataclass(Scenario, p.scenario, p.key), path)


def _kept(out: Path, sweep: Sweep) -> dict[str, dict]:
    """Rows of an earlier run of this sweep still valid, relabelled by the current points."""
    by_key = {p.key: p for p in sweep.points}
    columns = {f.name for f in arrow_schema(())}
    kept = {}
    for row in read_results(out / SWEEP_RESULTS):
        p = by_key.get(row["key"])
        if p is None or row["outcome"] == "error" or not columns <= set(row):
            continue  # not this sweep's, failed, or of a bench whose rows had fewer columns
        row = {k: v for k, v in row.items() if not k.startswith("param.")}
        kept[p.key] = {**row, "point": p.index, "variant": p.variant,
                       **{f"param.{k}": v for k, v in p.params.items()}}
    return kept


def _lost_row(point: Point, exc: BaseException) -> dict:
    """The row of a point whose task itself failed (its worker died, ...)."""
    text = f"{type(exc).__name__}: {' '.join(str(exc).split())[:500]}"
    return {**error_row(asdict(point), text), "worker_host": "", "worker_pid": 0}


def run_sweep(sweep: Sweep, out: Path, *, workers: int | None = None,
              address: str | None = None, fmu: Path | None = None,
              progress: bool | None = None, stop: threading.Event | None = None) -> SweepRun:
    """Runs the points of ``sweep`` not done yet; returns what it did. ``stop``: set (by a
    signal handler that only notes the signal) to end the sweep as a ``KeyboardInterrupt``
    in the driver's loop does: no point submitted after it, the rows finished kept."""
    from hil.plant.build import fmu_path

    out.mkdir(parents=True, exist_ok=True)
    (out / SWEEP_MANIFEST).write_text(json.dumps(sweep.manifest(), indent=2) + "\n")
    _write_points(out, sweep)
    rows = _kept(out, sweep)
    todo = [p for p in sweep.points if p.key not in rows]
    fmu_bytes = (fmu or fmu_path()).read_bytes()
    t0 = time.perf_counter()
    with ray_session(address, workers) as session:
        interrupted, errors, done, points_wall = _run_points(
            sweep, out, todo, rows, fmu_bytes, session, workers,
            Progress(f"sweep {sweep.name}", len(todo), progress), stop or threading.Event())
    return SweepRun(out, done, len(sweep.points) - len(todo), errors, session.nodes,
                    time.perf_counter() - t0, interrupted, points_wall)


class _Table:
    """The results table's writes: at most one per ``FLUSH_EVERY_S``, and after a write that
    took d seconds none for d / ``FLUSH_SHARE``."""

    def __init__(self, path: Path, axes):
        self.path, self.axes = path, axes
        self.next_s = time.perf_counter() + FLUSH_EVERY_S

    def write(self, rows: dict) -> None:
        t0 = time.perf_counter()
        write_results(self.path, list(rows.values()), self.axes)
        t1 = time.perf_counter()
        self.next_s = t1 + max(FLUSH_EVERY_S, (t1 - t0) / FLUSH_SHARE)

    def flush(self, rows: dict) -> None:
        if time.perf_counter() >= self.next_s:
            self.write(rows)


def _run_points(sweep: Sweep, out: Path, todo: list[Point], rows: dict, fmu_bytes: bytes,
                session: Session, workers: int | None, progress: Progress,
                stop: threading.Event) -> tuple[bool, int, int, float]:
    """(interrupted, errors, points run, their wall time [s]): the points of ``todo``, each
    worker given its next one as soon as its row is there, until ``stop`` is set or a
    ``KeyboardInterrupt`` comes."""
    import ray

    task, fmu_ref = point_task(), ray.put(fmu_bytes)
    limit = min(workers, session.cpus) if workers else session.cpus
    pending, queue, errors, done = {}, list(reversed(todo)), 0, 0
    table, interrupted, t0 = _Table(out / SWEEP_RESULTS, sweep.axes), False, time.perf_counter()

    def submit() -> None:
        while queue and len(pending) < limit:
            p = queue.pop()
            pending[task.remote(asdict(p), fmu_ref)] = p

    try:
        while not stop.is_set() and (queue or pending):
            submit()
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=STOP_POLL_S)
            if not ready:
                continue
            (ref,) = ready
            p = pending.pop(ref)
            submit()  # before the bookkeeping: the freed worker does not wait on the driver
            try:
                row = ray.get(ref)
            except ray.exceptions.RayError as exc:
                if stop.is_set():  # its worker ended with the stop (a Ctrl-C at the
                    break  # terminal reaches Ray's processes too): it runs on a rerun
                row = _lost_row(p, exc)
            rows[p.key] = row
            done += 1
            errors += row["outcome"] == "error"
            progress(done, errors)
            table.flush(rows)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        interrupted = interrupted or (stop.is_set() and bool(queue or pending))
        if interrupted:
            for ref in pending:
                ray.cancel(ref, force=True)
        table.write(rows)
    return interrupted, errors, done, time.perf_counter() - t0
