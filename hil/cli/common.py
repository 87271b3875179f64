"""What several commands share: the bus option's help, a scenario loaded with the overrides
of the command line, and the progress bar of a run (not a command: no ``add_parser``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil.errors import ConfigError

BUS_HELP = ("bus: a name in configs/bus (virtual, udp_multicast, socketcan, can0) or a YAML "
            "path; default vcan0 if it exists, else udp_multicast in a private namespace")
NETWORK_HELP = ("CANopen network file (default: the scenario's network, "
                "configs/canopen/crane.yaml)")
CONTROLLERS = ("afsmc", "smc")
MODES = ("lockstep", "realtime")


class ProgressBar:
    """A one-line progress bar on stderr (only when stderr is a terminal or forced)."""

    def __init__(self, label: str, enabled: bool | None = None, width: int = 30):
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.width = width

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        frac = done / total
        bar = "#" * int(frac * self.width)
        sys.stderr.write(f"\r{self.label} [{bar:<{self.width}}] {frac * 100:5.1f}% "
                         f"({done}/{total} cycles)")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def load_scenario(args: argparse.Namespace, mil: bool = False):
    """The scenario of ``args.config`` with the command line's ``--fault``, ``--controller``
    and ``--network``; its network is loaded here, so that a bad one stops the command before
    anything runs. Every problem comes in one ConfigError: the scenario's, its faults', its
    network's and EDS files', what a HIL run cannot do (not ``mil``) and, for ``mil``, a run
    that would not fit in memory."""
    from dataclasses import replace

    from hil.config.scenario import hil_problems, memory_problems, read_scenario

    scenario, problems = read_scenario(args.config)
    if scenario is None:
        raise ConfigError(str(args.config), problems)
    faults = _command_line_faults(getattr(args, "fault", None) or (), problems)
    scenario = replace(scenario, faults=scenario.faults + faults)
    if getattr(args, "controller", None):
        scenario = replace(scenario, controller=replace(scenario.controller,
                                                        kind=args.controller))
    if getattr(args, "network", None):
        scenario = replace(scenario, network=str(Path(args.network).resolve()))
    problems += _network_problems(scenario.network)
    problems += memory_problems(scenario, mil=True) if mil else hil_problems(scenario)
    if problems:
        raise ConfigError(str(args.config), list(dict.fromkeys(problems)))
    return scenario


def _command_line_faults(specs, problems: list[str]) -> tuple:
    """The ``--fault`` options as fault specs; each one that is wrong adds its problems."""
    from hil.config.faults import parse_fault

    faults = []
    for spec in specs:
        try:
            faults.append(parse_fault(spec))
        except ConfigError as exc:
            problems.extend(f"{exc.source}: {p}" for p in exc.problems)
    return tuple(faults)


def _network_problems(name: str) -> list[str]:
    """The problems of the network file and its EDS files, each naming its file."""
    from hil.canopen.network import load_network

    try:
        load_network(name)
    except ConfigError as exc:
        return [f"{exc.source}: {p}" for p in exc.problems]
    return []


def add_node_parser(subparsers, name: str, what: str) -> argparse.ArgumentParser:
    """The parser of a node run alone (``drive``, ``controller``): the options both have;
    the caller adds its own and its ``func``."""
    node = subparsers.add_parser(name, help=f"{what}, on a bus (standalone)")
    node.add_argument("config", type=Path, help="scenario YAML")
    node.add_argument("--bus", help=BUS_HELP)
    node.add_argument("--mode", choices=MODES, default="realtime")
    node.add_argument("--out", type=Path, default=Path("."),
                      help=f"directory for {name}.arrow, its events and counters "
                           "(default .)")
    node.add_argument("--recording-id", help="Rerun recording id to share with the other "
                      "side (default: a new one); writes DIR/" + name + ".rrd")
    node.add_argument("--no-recording", action="store_true", help="write no Rerun file")
    node.add_argument("--fault", action="append", metavar="KIND:KEY=VALUE,...",
                      help="inject a fault on this node's bus (repeatable)")
    node.add_argument("--network", help=NETWORK_HELP)
    return node


def write_output(text: str, out: Path | None) -> None:
    """A command's text output: into ``out`` (and a line saying so), else on stdout."""
    if out:
        Path(out).write_text(text)
        print(f"wrote {out}")
    else:
        sys.stdout.write(text)
