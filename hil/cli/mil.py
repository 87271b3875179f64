"""``crane-hil mil``: the model-in-the-loop run, FMU and controller in one process."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil.cli.common import CONTROLLERS, NETWORK_HELP, ProgressBar, load_scenario


def add_parser(subparsers) -> None:
    mil = subparsers.add_parser("mil", help="model-in-the-loop run: FMU and controller in one process")
    mil.add_argument("config", type=Path, help="scenario YAML, e.g. configs/paper_fig4.yaml")
    mil.add_argument("--out", type=Path, required=True, help="run directory to write")
    mil.add_argument("--network", help=NETWORK_HELP)
    mil.add_argument("--controller", choices=CONTROLLERS,
                     help="override controller.kind of the config")
    mil.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args, mil=True)  # validate before anything is built or run
    from hil.plant.build import fmu_path
    from hil.rundir.prepare import prepare_run_dir
    from hil.rundir.summary import summary_table
    from hil.runs.mil import run_mil, write_mil
    from hil.sweep.point import scenario_warnings

    prepare_run_dir(args.out)
    for line in scenario_warnings(scenario):  # after any error: that stays one line
        print(f"WARNING: {line}", file=sys.stderr)

    fmu = fmu_path()
    result = run_mil(scenario, fmu, progress=ProgressBar(f"mil {scenario.name}"))
    rd = write_mil(args.out, result)
    print(summary_table(result.summary))
    print(f"wrote {rd.summary}, {rd.signals}, {rd.node_table('controller')} and {rd.recording}")
    return 0
