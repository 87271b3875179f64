"""``results.parquet``: one row per point, columns as ``hil.rundir.schema.RESULTS`` declares.

Written whole each time (to a temporary file, then renamed), so a reader, or a sweep stopped
by Ctrl-C, finds every finished row and never half a table.
"""

from __future__ import annotations

import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from hil.rundir.schema import DIAG_PREFIX, METRIC_PREFIX, PARAM_PREFIX, RESULT_DIAGNOSTICS, \
    RESULT_METRICS, RESULTS


def arrow_schema(axes: tuple[str, ...] | list[str]) -> pa.Schema:
    fields = [pa.field(name, getattr(pa, kind)()) for name, kind in RESULTS]
    fields += [pa.field(PARAM_PREFIX + a, pa.float64()) for a in axes]
    fields += [pa.field(METRIC_PREFIX + m, pa.float64()) for m in RESULT_METRICS]
    fields += [pa.field(DIAG_PREFIX + d, pa.float64()) for d in RESULT_DIAGNOSTICS]
    return pa.schema(fields)


def write_results(path: Path, rows: list[dict], axes) -> None:
    schema = arrow_schema(axes)
    rows = sorted(rows, key=lambda r: r["point"])
    table = pa.table({f.name: pa.array([r[f.name] for r in rows], type=f.type)
                      for f in schema}, schema=schema)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def read_results(path: Path) -> list[dict]:
    """The rows of a results file, [] if there is none."""
    if not path.exists():
        return []
    return pq.read_table(path).to_pylist()
