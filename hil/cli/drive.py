"""``crane-hil drive``: the simulated drive and encoder alone, on a bus (the orchestrator
starts it as a process; it can also face a real master)."""

from __future__ import annotations

import argparse

from hil.cli.common import add_node_parser, load_scenario


def add_parser(subparsers) -> None:
    node = add_node_parser(subparsers, "drive", "the simulated drive and encoder alone")
    node.add_argument("--keep-running", action="store_true",
                      help="do not exit when the master stops the drive (Quick stop, then "
                           "Disable voltage)")
    node.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.bus.transport import resolve_bus
    from hil.rundir.prepare import prepare_run_dir
    from hil.runs.processes import drive_main

    scenario, bus = load_scenario(args), resolve_bus(args.bus)
    prepare_run_dir(args.out, node="drive")
    return drive_main(scenario, bus, args.mode, args.out,
                      exit_on_disable=not args.keep_running, recording_id=args.recording_id,
                      record=not args.no_recording)
