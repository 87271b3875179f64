"""``crane-hil probe``: the CANopen nodes on a bus, what they say of themselves."""

from __future__ import annotations

import argparse

from hil.cli.common import BUS_HELP


def add_parser(subparsers) -> None:
    probe = subparsers.add_parser("probe", help="the CANopen nodes on a bus: identity, device "
                                                "type, drive modes, PDO mapping (run it first)")
    probe.add_argument("--bus", help=BUS_HELP)
    probe.add_argument("--node", type=int, help="only this node id")
    probe.add_argument("--listen", type=float, default=1.0,
                       help="seconds to wait for answers (default 1)")
    probe.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.bus.echo import EchoFreeBus
    from hil.bus.transport import open_bus, resolve_bus
    from hil.canopen.probe import probe, table

    cfg = resolve_bus(args.bus)
    with open_bus(cfg) as bus:
        raw = bus.python_can
        raw = EchoFreeBus(raw) if cfg.interface == "udp_multicast" else raw
        infos = probe(raw, only=args.node, listen_s=args.listen)
    print(table(infos, cfg.name))
    return 0 if infos else 1
