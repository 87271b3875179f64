"""``crane-hil soak``: a long real-time run, the memory and CPU steal of every process;
exit 1 when a verdict (growth, peak RSS, disk per hour) fails or the run did not complete (a
run that recovered every fault, outcome ``recovered``, completed: the soak recovers machine
stalls on purpose)."""

from __future__ import annotations

import argparse
from pathlib import Path

from hil.cli.common import BUS_HELP


def add_parser(subparsers) -> None:
    soak = subparsers.add_parser("soak", help="real-time run of M minutes at 1 kHz: RSS of "
                                              "every process, CPU steal; table + DIR/soak.json")
    soak.add_argument("--minutes", type=float, required=True, help="length of the run")
    soak.add_argument("--bus", help=BUS_HELP)
    soak.add_argument("--out", type=Path, default=Path("runs/soak"),
                      help="directory (default runs/soak): soak.json, scenario.yaml, run/")
    soak.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.control.supervisor import EXIT_CODES
    from hil.runs.soak import run_soak

    result = run_soak(args.minutes, args.bus, args.out)
    whole = result["soak"]["run_exit_code"] in (EXIT_CODES["completed"], EXIT_CODES["recovered"])
    failed = (result["verdict"] == "fail" or result.get("peak_verdict") == "fail"
              or not result.get("disk", {}).get("ok", True))
    return 1 if failed or not whole else 0
