"""``crane-hil network export``: a network file in the flat form Lely's ``dcfgen`` reads."""

from __future__ import annotations

import argparse
from pathlib import Path

from hil.cli.common import write_output


def add_parser(subparsers) -> None:
    network = subparsers.add_parser("network", help="network files for other CANopen tools")
    actions = network.add_subparsers(dest="action", required=True)
    export = actions.add_parser("export", help="the flat YAML dcfgen reads (every node a "
                                               "top-level key with its dcf, as ros2_canopen's "
                                               "cogen.py writes it)")
    export.add_argument("source", help="a scenario (its network, its SYNC period) or a "
                                       "network file")
    export.add_argument("--out", type=Path, help="file to write (default: standard output)")
    network.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import yaml

    from hil.canopen.export import flattened
    from hil.canopen.network import load_network
    from hil.config.loader import parse_yaml
    from hil.config.yaml12 import read_config_text
    from hil.config.scenario import load_scenario

    data = parse_yaml(read_config_text(Path(args.source))) \
        if Path(args.source).is_file() else None
    if isinstance(data, dict) and "nodes" not in data and "master" not in data or \
            isinstance(data, dict) and "controller" in data:
        sc = load_scenario(args.source)
        flat = flattened(load_network(sc.network), round(sc.controller.period_s * 1e6))
    else:
        flat = flattened(load_network(args.source))
    text = yaml.safe_dump(flat, sort_keys=False)
    write_output(text, args.out)
    return 0
