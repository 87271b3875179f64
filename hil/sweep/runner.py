"""``crane-hil sweep``: a sweep's points on Ray, into ``DIR/results.parquet``.

The driver writes ``sweep.json`` (what the report needs) and ``points/<key>.yaml`` (each
point's resolved scenario: ``crane-hil mil DIR/points/<key>.yaml --out RUN`` reruns it alone),
keeps rows already done by an earlier run of the sweep (same key, an outcome other than
error), and runs the rest with at most ``workers`` in flight. Each finished row is kept; the
table is rewritten at most once a second and at the end, also when Ctrl-C ends the sweep.
"""

from __future__ import annotations

import json
import sys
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
              progress: bool | None = None) -> SweepRun:
    """Runs the points of ``sweep`` not done yet; returns what it did."""
    from hil.plant.build import fmu_path

    out.mkdir(parents=True, exist_ok=True)
    (out / SWEEP_MANIFEST).write_text(json.dumps(sweep.manifest(), indent=2) + "\n")
    _write_points(out, sweep)
    rows = _kept(out, sweep)
    todo = [p for p in sweep.points if p.key not in rows]
    fmu_bytes = (fmu or fmu_path()).read_bytes()
    t0 = time.perf_counter()
    with ray_session(address, workers) as session:
        interrupted, errors, done = _run_points(
            sweep, out, todo, rows, fmu_bytes, session, workers,
            Progress(f"sweep {sweep.name}", len(todo), progress))
    return SweepRun(out, done, len(sweep.points) - len(todo), errors, session.nodes,
                    time.perf_counter() - t0, interrupted)


def _run_points(sweep: Sweep, out: Path, todo: list[Point], rows: dict, fmu_bytes: bytes,
                session: Session, workers: int | None,
                progress: Progress) -> tuple[bool, int, int]:
    import ray

    task, fmu_ref = point_task(), ray.put(fmu_bytes)
    limit = min(workers, session.cpus) if workers else session.cpus
    pending, queue, errors, flushed = {}, list(reversed(todo)), 0, time.perf_counter()
    done = 0
    interrupted = False
    try:
        while queue or pending:
            while queue and len(pending) < limit:
                p = queue.pop()
                pending[task.remote(asdict(p), fmu_ref)] = p
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            p = pending.pop(ref)
            try:
                row = ray.get(ref)
            except ray.exceptions.RayError as exc:
                row = _lost_row(p, exc)
            rows[p.key] = row
            done += 1
            errors += row["outcome"] == "error"
            progress(done, errors)
            if time.perf_counter() - flushed >= FLUSH_EVERY_S:
                write_results(out / SWEEP_RESULTS, list(rows.values()), sweep.axes)
                flushed = time.perf_counter()
    except KeyboardInterrupt:
        interrupted = True
        for ref in pending:
            ray.cancel(ref, force=True)
    finally:
        write_results(out / SWEEP_RESULTS, list(rows.values()), sweep.axes)
    return interrupted, errors, done
