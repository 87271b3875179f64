"""``crane-hil probe``: the CANopen nodes on a bus, what they say of themselves."""

from __future__ import annotations

import argparse

from hil.cli.common import BUS_HELP

MAX_LISTEN_S = 600.0  # a node that has not answered in 10 min will not


def _node_id(text: str) -> int:
    """A CANopen node id, 1..127 (argparse's one-line error otherwise)."""
    try:
        value = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= value <= 127:
        raise argparse.ArgumentTypeError(f"{value} is not a node id (1..127)")
    return value


def _listen_s(text: str) -> float:
    """Seconds to listen, > 0 and <= MAX_LISTEN_S."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 < value <= MAX_LISTEN_S:
        raise argparse.ArgumentTypeError(f"{value:g} s must be > 0 and <= {MAX_LISTEN_S:g}")
    return value


def add_parser(subparsers) -> None:
    probe = subparsers.add_parser("probe", help="the CANopen nodes on a bus: identity, device "
                                                "type, drive modes, PDO mapping (run it first)")
    probe.add_argument("--bus", help=BUS_HELP)
    probe.add_argument("--node", type=_node_id, help="only this node id (1..127)")
    probe.add_argument("--listen", type=_listen_s, default=1.0,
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
