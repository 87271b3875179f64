"""``crane-hil dbc``: the DBC of a network file, for tools that read DBC (cantools, SavvyCAN)."""

from __future__ import annotations

import argparse
from pathlib import Path

from hil.cli.common import write_output


def add_parser(subparsers) -> None:
    dbc = subparsers.add_parser("dbc", help="the DBC of a network file (configs/crane.dbc is "
                                            "the default network's)")
    dbc.add_argument("--network", default="canopen/crane.yaml",
                     help="network file (default configs/canopen/crane.yaml)")
    dbc.add_argument("--out", type=Path, help="file to write (default: standard output)")
    dbc.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.canopen.dbc import dbc_text
    from hil.canopen.network import load_network

    text = dbc_text(load_network(args.network))
    write_output(text, args.out)
    return 0
