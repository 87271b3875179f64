"""``crane-hil report DIR`` on a sweep directory (``results.parquet`` and ``sweep.json``).

- robustness maps: each metric of ``MAP_METRICS`` over the grid axes, the variants side by
  side: a line per variant over one axis, a heat map per variant over two (the first two
  grid axes; any further axis and the random samples are reduced by the worst value);
- distributions: over the random samples, a histogram per variant for each metric;
- pass/fail: each point judged against the sweep file's ``thresholds`` (``{metric: {max: v,
  min: v}}``; a metric not measured, NaN, fails), counted per variant;
- the worst points: by the first threshold's metric (else the RMS error), with the command
  that reruns each alone (``crane-hil mil DIR/points/<key>.yaml``).

Written to ``DIR/report/``: PNG figures and ``sweep.md`` (the tables, also printed).
``sweep_report(directory, out)`` is what the ``report`` command calls for a directory holding
a ``results.parquet``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hil.errors import RunDirError
from hil.rundir.schema import METRIC_PREFIX, PARAM_PREFIX, SWEEP_MANIFEST, SWEEP_POINTS, \
    SWEEP_RESULTS

MAP_METRICS = ("rms_error_m", "max_abs_sway_after_settle_rad", "peak_force_after_startup_n",
               "chattering_after_startup_n_per_s", "command_beyond_limit_share")
WORST = 10
DPI = 110


def is_sweep(directory: Path) -> bool:
    return (Path(directory) / SWEEP_RESULTS).is_file()


def load(directory: Path) -> tuple[dict, list[dict]]:
    """(the manifest, the rows) of a sweep directory."""
    directory = Path(directory)
    if not is_sweep(directory):
        raise RunDirError(f"{directory}: no {SWEEP_RESULTS} (not a sweep directory)")
    manifest_path = directory / SWEEP_MANIFEST
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    return manifest, pq.read_table(directory / SWEEP_RESULTS).to_pylist()


def passes(row: dict, thresholds: dict) -> tuple[bool, list[str]]:
    """Whether a row meets every threshold, and the ones it misses (``metric > max`` ...)."""
    if row["outcome"] == "error":
        return False, ["error"]
    missed = []
    for metric, bound in thresholds.items():
        v = row.get(METRIC_PREFIX + metric)
        v = math.nan if v is None else v
        if "max" in bound and not v <= bound["max"]:
            missed.append(f"{metric} {v:.4g} > {bound['max']:g}")
        if "min" in bound and not v >= bound["min"]:
            missed.append(f"{metric} {v:.4g} < {bound['min']:g}")
    return not missed, missed


def _variants(manifest: dict, rows: list[dict]) -> list[str]:
    seen = list(manifest.get("variants") or [])
    return seen + sorted({r["variant"] for r in rows} - set(seen))


def pass_table(manifest: dict, rows: list[dict]) -> list[str]:
    thresholds = manifest.get("thresholds") or {}
    text = ", ".join(f"{m} {' '.join(f'{k} {v:g}' for k, v in b.items())}"
                     for m, b in thresholds.items()) or "none given"
    lines = [f"Thresholds: {text}.", "", "| variant | points | pass | fail | diverged | error | assumptions violated |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for v in _variants(manifest, rows):
        mine = [r for r in rows if r["variant"] == v]
        ok = sum(passes(r, thresholds)[0] for r in mine)
        lines.append(f"| {v} | {len(mine)} | {ok} | {len(mine) - ok} | "
                     f"{sum(r['outcome'] == 'diverged' for r in mine)} | "
                     f"{sum(r['outcome'] == 'error' for r in mine)} | "
                     f"{sum(bool(r.get('warnings')) for r in mine)} |")
    return lines


def worst_table(directory: Path, manifest: dict, rows: list[dict], n: int = WORST) -> list[str]:
    thresholds = manifest.get("thresholds") or {}
    metric = next(iter(thresholds), "rms_error_m")
    key = METRIC_PREFIX + metric

    def badness(r: dict) -> float:
        v = r.get(key)
        return math.inf if r["outcome"] == "error" or v is None or math.isnan(v) else v

    axes = manifest.get("axes") or []
    lines = [f"Worst {min(n, len(rows))} points by {metric}:", "",
             "| variant | " + " | ".join(axes) + f" | {metric} | outcome | rerun alone |",
             "| --- | " + " | ".join("---:" for _ in axes) + " | ---: | --- | --- |"]
    for r in sorted(rows, key=badness, reverse=True)[:n]:
        params = " | ".join(f"{r.get(PARAM_PREFIX + a, math.nan):.4g}" for a in axes)
        value = r.get(key)
        value = math.nan if value is None else value
        rerun = (f"`crane-hil mil {directory / SWEEP_POINTS / (r['key'] + '.yaml')} "
                 f"--out runs/{r['key']}`")
        lines.append(f"| {r['variant']} | {params} | {value:.4g} | "
                     f"{r['outcome']}{': ' + r['error'] if r['error'] else ''} | {rerun} |")
    return lines


def map_table(manifest: dict, rows: list[dict], metric: str) -> list[str]:
    """The metric over the first grid axis (rows) and the variants (columns), or over the
    first two grid axes per variant: the worst over every other parameter."""
    grid = manifest.get("grid_axes") or []
    if not grid:
        return []
    variants = _variants(manifest, rows)
    by = {v: _worst_over([r for r in rows if r["variant"] == v], grid[:2], metric)
          for v in variants}
    if len(grid) == 1:
        xs = sorted({k for d in by.values() for k in d})
        return [f"{metric} (worst over the other parameters):", "",
                f"| {grid[0]} | " + " | ".join(variants) + " |",
                "| ---: |" + " ---: |" * len(variants),
                *(f"| {x[0]:g} | " + " | ".join(f"{by[v].get(x, math.nan):.4g}"
                                                 for v in variants) + " |" for x in xs)]
    xs = sorted({k[0] for d in by.values() for k in d})
    ys = sorted({k[1] for d in by.values() for k in d})
    lines = [f"{metric} (worst over the other parameters), {grid[0]} down, {grid[1]} across:",
             ""]
    lines += [f"| {grid[0]} | variant | " + " | ".join(f"{y:g}" for y in ys) + " |",
              "| ---: | --- |" + " ---: |" * len(ys)]
    for x in xs:
        for v in variants:
            lines.append(f"| {x:g} | {v} | " + " | ".join(
                f"{by[v].get((x, y), math.nan):.4g}" for y in ys) + " |")
    return lines


def _values(rows: list[dict], metric: str) -> np.ndarray:
    return np.array([math.nan if r.get(METRIC_PREFIX + metric) is None
                     else r[METRIC_PREFIX + metric] for r in rows], dtype=float)


def _worst_over(rows: list[dict], axes: list[str], metric: str) -> dict[tuple, float]:
    """The metric per value of ``axes``, the worst (largest) over every other parameter."""
    out: dict[tuple, float] = {}
    for r, v in zip(rows, _values(rows, metric)):
        k = tuple(r[PARAM_PREFIX + a] for a in axes)
        v = math.inf if r["outcome"] == "error" else v
        out[k] = v if k not in out or not v <= out[k] else out[k]
    return out


def _map_figure(manifest: dict, rows: list[dict], metric: str) -> Figure | None:
    grid = manifest.get("grid_axes") or []
    variants = _variants(manifest, rows)
    if not grid:
        return None
    if len(grid) == 1:
        fig = Figure(figsize=(7, 4.5))
        ax = fig.add_subplot()
        for v in variants:
            worst = _worst_over([r for r in rows if r["variant"] == v], grid, metric)
            xs = sorted(worst)
            ax.plot([x[0] for x in xs], [worst[x] for x in xs], "o-", label=v)
        ax.set_xlabel(grid[0])
        ax.set_ylabel(metric)
        ax.legend()
        ax.grid(alpha=0.3)
    else:
        fig = Figure(figsize=(5 * len(variants), 4.5))
        xs = sorted({r[PARAM_PREFIX + grid[0]] for r in rows})
        ys = sorted({r[PARAM_PREFIX + grid[1]] for r in rows})
        data = {v: _worst_over([r for r in rows if r["variant"] == v], grid[:2], metric)
                for v in variants}
        finite = [z for d in data.values() for z in d.values() if math.isfinite(z)]
        lo, hi = (min(finite), max(finite)) if finite else (0.0, 1.0)
        for i, v in enumerate(variants):
            ax = fig.add_subplot(1, len(variants), i + 1)
            z = np.array([[data[v].get((x, y), math.nan) for x in xs] for y in ys])
            image = ax.imshow(np.where(np.isfinite(z), z, np.nan), origin="lower",
                              aspect="auto", vmin=lo, vmax=hi, cmap="viridis")
            for (yi, xi), value in np.ndenumerate(z):
                ax.text(xi, yi, f"{value:.3g}", ha="center", va="center", fontsize=7,
                        color="white")
            ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
            ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
            ax.set_xlabel(grid[0])
            ax.set_ylabel(grid[1])
            ax.set_title(v)
        fig.colorbar(image, ax=fig.axes)
    fig.suptitle(f"{manifest.get('name', 'sweep')}: {metric} (worst over the other parameters)")
    return fig


def _distribution_figure(manifest: dict, rows: list[dict], metric: str) -> Figure | None:
    if not manifest.get("random_axes"):
        return None
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    for v in _variants(manifest, rows):
        values = _values([r for r in rows if r["variant"] == v], metric)
        values = values[np.isfinite(values)]
        if len(values):
            ax.hist(values, bins=min(30, max(5, len(values) // 3)), alpha=0.5,
                    label=f"{v} (n={len(values)}, p50 {np.median(values):.3g})")
    ax.set_xlabel(metric)
    ax.set_ylabel("points")
    ax.legend()
    fig.suptitle(f"{manifest.get('name', 'sweep')}: {metric} over the random samples")
    return fig


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI, format="png", facecolor="white")
    return path


def sweep_report(directory: Path, out: Path | None = None) -> list[Path]:
    """Writes the figures and ``sweep.md`` of a sweep directory; returns what it wrote."""
    directory = Path(directory)
    manifest, rows = load(directory)
    out = Path(out) if out else directory / "report"
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for metric in manifest.get("report_metrics") or MAP_METRICS:
        for kind, make in (("map", _map_figure), ("distribution", _distribution_figure)):
            fig = make(manifest, rows, metric)
            if fig is not None:
                written.append(_save(fig, out / f"{kind}_{metric}.png"))
    lines = [f"# Sweep {manifest.get('name', directory.name)}", "",
             manifest.get("description", ""), "", *pass_table(manifest, rows), ""]
    for metric in manifest.get("report_metrics") or MAP_METRICS:
        if table := map_table(manifest, rows, metric):
            lines += [*table, ""]
    lines += worst_table(directory, manifest, rows)
    text = "\n".join(lines) + "\n"
    (out / "sweep.md").write_text(text)
    print(text)
    return [*written, out / "sweep.md"]
