"""``crane-hil fmu build``: the crane FMU (FMI 2.0, or 3.0 with ``--fmi-version 3``), built
from fmu/src (cached)."""

from __future__ import annotations

import argparse


def add_parser(subparsers) -> None:
    fmu = subparsers.add_parser("fmu", help="the plant FMU")
    fmu_sub = fmu.add_subparsers(dest="fmu_command", required=True)
    build = fmu_sub.add_parser("build", help="build the FMU from fmu/src (cached) and print its path")
    build.add_argument("--force", action="store_true", help="rebuild even if cached")
    build.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                       help="FMI 2.0 or 3.0 co-simulation (default: 2)")
    build.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.plant.build import build_fmu

    print(build_fmu(force=args.force, fmi_version=args.fmi_version))
    return 0
