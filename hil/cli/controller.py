"""``crane-hil controller``: the controller (the CANopen master) alone, on a bus (the
orchestrator starts it as a process; it can also face a real drive)."""

from __future__ import annotations

import argparse

from hil.cli.common import CONTROLLERS, add_node_parser, load_scenario


def add_parser(subparsers) -> None:
    node = add_node_parser(subparsers, "controller", "the controller (master) alone")
    node.add_argument("--controller", choices=CONTROLLERS)
    node.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.bus.transport import resolve_bus
    from hil.rundir.prepare import prepare_run_dir
    from hil.runs.processes import controller_main

    scenario, bus = load_scenario(args), resolve_bus(args.bus)
    prepare_run_dir(args.out, node="controller")
    return controller_main(scenario, bus, args.mode, args.out,
                           recording_id=args.recording_id, record=not args.no_recording)
