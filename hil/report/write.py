"""PNG figures of run directories, after the paper's Fig. 3, 4 and 5, and a comparison table.

``write_report(run_dirs, out)`` writes, into ``out`` (default: the first run dir / "report"):

- ``<name>_paper.png`` for every run: (a) trolley position x and reference x_ref, (b) sway
  angle phi, (c) control effort (force applied by the drive, the command lighter) and, when
  the payload mass varies (Fig. 5), (d) payload mass;
- ``<name>_timing.png`` for every HIL run (a run dir with ``controller.arrow``, not MIL): SYNC lateness,
  RTT and compute time of the controller, the SYNC period seen by the drive, and a
  histogram of the SYNC lateness;
- ``<name>_diagnostics.png`` for every run whose controller table holds the law's internals:
  theta at its projection bounds, the terms of the command, the sigma phase portrait
  (``diagnostics``);
- for every scenario given with two or more controllers: ``<scenario>_comparison.png``
  (position error, sway and force per controller overlaid) and ``<scenario>_comparison.md``
  (the control metrics per controller; also printed).

``<name>`` is the run directory's name. Rows with NaN (a HIL cycle one side did not record)
are left out of the lines; a missing column leaves its curve or panel out. The figures are
drawn by ``paper``, ``timing`` and ``comparison``.
"""

from __future__ import annotations

from pathlib import Path

from hil.errors import RunDirError
from hil.report.comparison import comparison_table, plot_comparison
from hil.report.diagnostics import has_diagnostics, plot_diagnostics
from hil.report.paper import plot_paper
from hil.report.run import Run, load_run
from hil.report.style import safe_filename
from hil.report.timing import TIMING_COLUMNS, plot_timing


def write_report(run_dirs: list[Path], out: Path | None = None) -> list[Path]:
    """Writes the figures (and comparison tables) of the run dirs into ``out``.

    ``out`` defaults to the first run dir / "report". Returns the files written, in order, and
    prints one line per file (and each comparison table).
    """
    if not run_dirs:
        raise RunDirError("report: no run directory given")
    runs = [load_run(d) for d in run_dirs]
    out = Path(out) if out is not None else Path(run_dirs[0]) / "report"
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def done(path: Path) -> None:
        written.append(path)
        print(f"wrote {path}")

    names: dict[str, int] = {}
    for run in runs:
        base = safe_filename(run.name)
        names[base] = names.get(base, 0) + 1
        if names[base] > 1:  # two dirs with the same name: do not overwrite
            base = f"{base}_{names[base]}"
        done(plot_paper(run, out / f"{base}_paper.png"))
        if run.mode != "mil" and run.controller is not None and any(
                k in run.controller for k in TIMING_COLUMNS):  # a MIL run has no bus timing
            done(plot_timing(run, out / f"{base}_timing.png"))
        if has_diagnostics(run):
            done(plot_diagnostics(run, out / f"{base}_diagnostics.png"))

    by_scenario: dict[str, list[Run]] = {}
    for run in runs:
        by_scenario.setdefault(run.scenario, []).append(run)
    for scenario, group in by_scenario.items():
        if len({r.controller_kind for r in group}) < 2:
            continue
        group = sorted(group, key=lambda r: (r.controller_kind, r.name))
        base = safe_filename(scenario)
        table = comparison_table(scenario, group)
        print(table)
        md = out / f"{base}_comparison.md"
        md.write_text(table)
        done(plot_comparison(scenario, group, out / f"{base}_comparison.png"))
        done(md)
    return written
