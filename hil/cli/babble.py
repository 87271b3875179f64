"""``crane-hil babble``: a babbling node, the process of a babble fault (the orchestrator
starts it before time zero)."""

from __future__ import annotations

import argparse

from hil.cli.common import BUS_HELP


def add_parser(subparsers) -> None:
    babble = subparsers.add_parser("babble", help="a babbling node (a babble fault of a run; "
                                                  "the orchestrator starts it)")
    babble.add_argument("--bus", help=BUS_HELP)
    babble.add_argument("--spec", required=True, help="the babble fault, as JSON")
    babble.add_argument("--t0", type=float,
                        help="the run's time zero on the monotonic clock: the window in wall "
                             "time from it (default: time zero is the first line of stdin, "
                             "after it is ready, and each later line the run's time [s])")
    babble.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.bus.transport import resolve_bus
    from hil.runs.processes import babble_main

    return babble_main(resolve_bus(args.bus), args.spec, args.t0)
