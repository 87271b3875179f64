"""hil.report: the paper figures, the timing figure and the controller comparison."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
from matplotlib.image import imread  # noqa: E402

from hil.errors import CraneHilError  # noqa: E402
from hil.runs.mil import run_mil  # noqa: E402
from hil.rundir.files import read_node, read_signals, write_node, write_run  # noqa: E402
from hil.report.comparison import (  # noqa: E402
    COMPARISON_METRICS,
    comparison_rows,
    comparison_table,
)
from hil.report.run import load_run  # noqa: E402
from hil.report.write import write_report  # noqa: E402
from hil.rundir.schema import SIGNALS, Schema, Table  # noqa: E402
from hil.config.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _short_fig5(kind: str):
    """paper_fig5 cut to 2 s; the first payload change moved to 1 s so the mass varies."""
    s = load_scenario(ROOT / "configs" / "paper_fig5.yaml")
    changes = tuple(replace(c, at_s=c.at_s - 1.0) for c in s.payload.changes)
    return replace(s, run=replace(s.run, duration_s=2.0, settle_time_s=1.0),
                   payload=replace(s.payload, changes=changes),
                   controller=replace(s.controller, kind=kind))


@pytest.fixture(scope="module")
def runs(tmp_path_factory, crane_fmu) -> dict[str, Path]:
    """Two MIL run dirs of the same (short) scenario: afsmc and smc."""
    base = tmp_path_factory.mktemp("report_runs")
    out = {}
    for kind in ("afsmc", "smc"):
        result = run_mil(_short_fig5(kind), crane_fmu)
        out[kind] = write_run(base / f"fig5_{kind}", result.signals, result.summary)
    return out


@pytest.fixture(scope="module")
def report(runs, tmp_path_factory) -> tuple[Path, list[Path], str]:
    """write_report of the two runs: (out dir, files written, what it printed)."""
    out = tmp_path_factory.mktemp("report") / "rep"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        written = write_report([runs["smc"], runs["afsmc"]], out)
    return out, written, buf.getvalue()


def _copy_run(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True)
    for name in ("signals.csv", "summary.json"):
        shutil.copy(src / name, dst / name)
    return dst


def _write_signals(path: Path, sig: dict[str, np.ndarray]) -> None:
    names = list(sig)
    np.savetxt(path, np.column_stack([sig[n] for n in names]), delimiter=",", fmt="%.17g",
               header=",".join(names), comments="")


def assert_good_png(path: Path, *, width: int = 1200, height: int | None = None) -> np.ndarray:
    """A real PNG of the expected size with something drawn on it."""
    assert path.is_file(), path
    assert path.read_bytes()[:8] == PNG_MAGIC
    assert path.stat().st_size > 20_000  # a blank 1200x960 PNG is a few kB
    img = imread(path)
    h, w = img.shape[:2]
    assert w == width
    if height is not None:
        assert h == height
    assert 600 <= h <= 1400
    rgb = img[..., :3]
    assert float(rgb.std()) > 0.05, "image is (almost) uniform"
    non_white = np.mean(np.any(rgb < 0.9, axis=-1))
    assert 0.03 < non_white < 0.9, f"{non_white:.3f} of the pixels drawn"
    # colour: the curves are not all grey
    assert float(np.max(np.ptp(rgb, axis=-1))) > 0.3
    return img


# ----------------------------------------------------------------------------- figures


def test_paper_figures_and_comparison(report):
    out, written, printed = report
    names = [p.name for p in written]
    assert names == ["fig5_smc_paper.png", "fig5_afsmc_paper.png",
                     "paper_fig5_comparison.png", "paper_fig5_comparison.md"]
    assert all(p.parent == out and p.is_file() for p in written)
    for p in written:  # one line per file
        assert printed.count(f"wrote {p}\n") == 1
    # the mass varies: 4 panels (10 x 9 in at 120 dpi)
    assert_good_png(out / "fig5_afsmc_paper.png", height=1080)
    assert_good_png(out / "fig5_smc_paper.png", height=1080)
    assert_good_png(out / "paper_fig5_comparison.png", height=960)
    assert not (out / "fig5_afsmc_timing.png").exists()  # MIL: no timing figure
    assert "| afsmc |" in printed and "| smc |" in printed  # the table is printed


def test_comparison_table_matches_summaries(runs, report):
    out = report[0]
    md = (out / "paper_fig5_comparison.md").read_text()
    lines = [ln for ln in md.splitlines() if ln.startswith("| ")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    body = [[c.strip() for c in ln.strip("|").split("|")] for ln in lines[2:]]
    assert len(body) == 2
    assert [r[0] for r in body] == ["afsmc", "smc"]  # one row per controller
    for row in body:
        summary = json.loads((runs[row[0]] / "summary.json").read_text())
        assert row[1] == runs[row[0]].name
        for label, key, unit, scale in COMPARISON_METRICS:
            cell = row[header.index(f"{label} [{unit}]")]
            expected = summary["control"][key] * scale
            assert float(cell) == pytest.approx(expected, rel=6e-4, abs=1e-12), (row[0], key)
    # and the numbers behind the table are the summaries' own
    loaded = [load_run(runs["afsmc"]), load_run(runs["smc"])]
    for run, row in zip(loaded, comparison_rows(loaded)):
        assert row["controller"] == run.summary["controller"]
        for _, key, _, _ in COMPARISON_METRICS:
            assert row[key] == run.summary["control"][key]


def test_payload_panel_only_when_mass_varies_and_missing_column(runs, tmp_path):
    const = _copy_run(runs["afsmc"], tmp_path / "const")
    sig = read_signals(const / "signals.csv").as_dict()
    sig["payload_mass"] = np.full_like(sig["t"], 2.0)
    _write_signals(const / "signals.csv", sig)
    missing = _copy_run(runs["afsmc"], tmp_path / "nomass")
    del sig["payload_mass"]
    _write_signals(missing / "signals.csv", sig)
    written = write_report([const, missing])  # default out: the first dir / report
    # one controller only: no comparison
    assert written == [const / "report" / "const_paper.png", const / "report" / "nomass_paper.png"]
    for p in written:  # 3 panels: 10 x 8 in
        assert_good_png(p, height=960)


# ----------------------------------------------------------------------------- HIL-like


def _write_table(dst: Path, node: str, columns: tuple[str, ...], rows: np.ndarray) -> None:
    write_node(dst, node, Table(Schema(node, columns), rows), [], {})


def _fabricate_hil(src: Path, dst: Path, *, mode: str = "realtime") -> Path:
    """A HIL run dir: signals with lost cycles (NaN), controller.arrow and drive.arrow."""
    _copy_run(src, dst)
    sig = read_signals(dst / "signals.csv").as_dict()
    n = len(sig["t"])
    rng = np.random.default_rng(0)
    lost_master = rng.choice(n, 40, replace=False)  # the controller missed these SYNCs
    for name in ("x_ref", "force_cmd", "sigma"):
        sig[name][lost_master] = np.nan
    sig["force_applied"][n - 100:] = np.nan
    sig["t"][5] = np.nan  # a row without time is dropped
    _write_signals(dst / "signals.csv", sig)

    t = np.arange(n) * 1e-3
    late = rng.gamma(2.0, 8.0, n)
    late[rng.choice(n, 5, replace=False)] += 400.0
    rtt = 90.0 + rng.gamma(2.0, 20.0, n)
    rtt[lost_master] = np.nan
    compute = 12.0 + rng.gamma(1.5, 3.0, n)
    slack = 1000.0 - rtt - compute
    ccols = ("seq", "t", "force_cmd", "sync_lateness_us", "rtt_us", "compute_us", "slack_us")
    _write_table(dst, "controller", ccols,
                 np.column_stack([np.arange(n), t, sig["force_cmd"], late, rtt, compute, slack]))
    dt = 1e-3 + rng.normal(0.0, 5e-6, n)
    dt[0] = 0.0  # no SYNC before the first one
    own = np.zeros(n)
    own[n - 100:] = 1.0  # SYNCs stopped: the drive ran on its own timer
    _write_table(dst, "drive", ("seq", "t", "dt", "own_timer"),
                 np.column_stack([np.arange(n), t, dt, own]))
    summary = json.loads((dst / "summary.json").read_text())
    summary["run"].update(mode=mode, bus="virtual:test")
    summary["control"]["chattering_n_per_s"] = None  # a metric that was not measured
    summary["timing"] = {"sync_lateness_us": {"p50": 13.0, "p99": 50.0, "max": 420.0}}
    (dst / "summary.json").write_text(json.dumps(summary))
    return dst


def test_hil_run_gives_timing_figure_and_handles_nan(runs, tmp_path):
    hil = _fabricate_hil(runs["afsmc"], tmp_path / "hil")
    written = write_report([hil], tmp_path / "rep")
    assert [p.name for p in written] == ["hil_paper.png", "hil_timing.png"]
    assert_good_png(written[0], height=1080)
    assert_good_png(written[1], height=960)
    # a metric the run did not measure (null in summary.json) shows as n/a in the table
    table = comparison_table("paper_fig5", [load_run(hil), load_run(runs["smc"])])
    row = next(ln for ln in table.splitlines() if ln.startswith("| afsmc |"))
    assert "n/a" in row and "| realtime |" in row


def test_lockstep_timing_with_constant_values(runs, tmp_path):
    from hil.report.timing import plot_timing

    hil = _fabricate_hil(runs["afsmc"], tmp_path / "lock", mode="lockstep")
    ctl = read_node(hil, "controller").table
    rows, cols = ctl.array.copy(), ctl.columns
    rows[:, cols.index("sync_lateness_us")] = 0.0  # lockstep: never late
    _write_table(hil, "controller", cols, rows)
    drive = read_node(hil, "drive").table
    drows, dcols = drive.array.copy(), drive.columns
    drows[1:, dcols.index("dt")] = 1e-3
    _write_table(hil, "drive", dcols, drows)
    path = plot_timing(load_run(hil), tmp_path / "lock_timing.png")
    assert_good_png(path, height=960)


# ----------------------------------------------------------------------------- errors, CLI


def test_not_a_run_dir(tmp_path):
    with pytest.raises(CraneHilError, match="signals.csv"):
        write_report([tmp_path])
    with pytest.raises(CraneHilError, match="not a run directory"):
        write_report([tmp_path / "nope"])


def test_cli_report(runs, tmp_path, capsys):
    from hil.cli import main

    out = tmp_path / "cli"
    assert main(["report", str(runs["afsmc"]), "--out", str(out)]) == 0
    assert (out / "fig5_afsmc_paper.png").is_file()
    assert capsys.readouterr().out == f"wrote {out / 'fig5_afsmc_paper.png'}\n"
    assert main(["report", str(tmp_path / "missing")]) == 1


def test_signal_columns_are_the_documented_ones():
    # the report reads these names; a rename in the schema must not go unnoticed
    for name in ("t", "x", "phi", "x_ref", "force_cmd", "force_applied", "payload_mass"):
        assert name in SIGNALS.columns
