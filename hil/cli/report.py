"""``crane-hil report``: the PNG figures of run directories, or the report of a sweep
directory (``hil.report.sweep``)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers) -> None:
    report = subparsers.add_parser("report", help="PNG figures (paper Fig. 3-5, timing, "
                                                  "controller comparison) of run directories")
    report.add_argument("dirs", nargs="+", type=Path,
                        help="run directories, or one sweep directory (results.parquet)")
    report.add_argument("--out", type=Path,
                        help="directory for the figures (default: FIRST_DIR/report)")
    report.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.report.sweep import is_sweep, sweep_report
    from hil.report.write import write_report

    if len(args.dirs) == 1 and is_sweep(args.dirs[0]):
        sweep_report(args.dirs[0], args.out)
        return 0
    write_report(args.dirs, args.out)
    return 0
