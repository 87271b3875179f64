"""``crane-hil log``: every frame on a bus into a BLF file, the bus logger of a run."""

from __future__ import annotations

import argparse
from pathlib import Path

from hil.cli.common import BUS_HELP


def add_parser(subparsers) -> None:
    log = subparsers.add_parser("log", help="log every frame on a bus to a BLF file until SIGINT")
    log.add_argument("--bus", help=BUS_HELP)
    log.add_argument("--out", type=Path, required=True, help="BLF file")
    log.add_argument("--priority", type=int, choices=range(1, 100), metavar="1-99",
                     help="SCHED_FIFO priority (below the nodes' 60 and 70; default: normal "
                          "scheduling, as a run's logger)")
    log.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.bus.transport import resolve_bus
    from hil.runs.processes import logger_main

    return logger_main(resolve_bus(args.bus), args.out, args.priority)
