"""``crane-hil run``: the HIL run over CAN, drive and controller as processes (threads on
the virtual bus); its exit code is the run's outcome (``hil.control.supervisor.EXIT_CODES``)."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from hil.cli.common import BUS_HELP, CONTROLLERS, MODES, NETWORK_HELP, ProgressBar, load_scenario

if TYPE_CHECKING:
    from hil.runs.children import Interrupts


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("run", help="HIL run over CAN: drive and controller processes")
    parser.add_argument("config", type=Path, help="scenario YAML")
    parser.add_argument("--out", type=Path, required=True, help="run directory to write")
    parser.add_argument("--bus", help=BUS_HELP)
    parser.add_argument("--mode", choices=MODES, default="realtime",
                        help="realtime: SYNC every period of wall time (default); lockstep: "
                             "deterministic, as fast as the bus allows")
    parser.add_argument("--fault", action="append", metavar="KIND:KEY=VALUE,...",
                        help="inject a fault (repeatable), e.g. drop:ids=0x181,probability=0.01; "
                             "see docs/faults.md")
    parser.add_argument("--network", help=NETWORK_HELP)
    parser.add_argument("--controller", choices=CONTROLLERS,
                        help="override controller.kind of the config")
    parser.add_argument("--no-recording", action="store_true",
                        help="write no Rerun recording (to measure what recording costs)")
    parser.set_defaults(func=run)


def _stop_signals(handler) -> None:
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, handler)


def run(args: argparse.Namespace) -> int:
    # SIGTERM stops a run as Ctrl-C does (exit 130). Neither raises where it lands: it is
    # noted (Interrupts) and acted on between the steps of the start-up, and by the run
    # itself once it is on (its summary then says interrupted). A KeyboardInterrupt raised
    # wherever the signal lands can land inside a library's exec() of generated source (a
    # dataclass's methods are made so), which makes Python end by SIGINT whatever the
    # command returns (exit -2, not 130), or inside an import, which then fails with
    # another error. The handlers are given back at the end: a caller in the same process
    # (a test) must not be left ignoring SIGINT, which every process it starts afterwards
    # would inherit.
    from hil.runs.children import Interrupts

    before = [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)]
    try:
        with Interrupts() as interrupts:
            return _run(args, interrupts)
    finally:
        for signum, handler in zip((signal.SIGINT, signal.SIGTERM), before):
            signal.signal(signum, handler)


def _unless_stopped(interrupts: Interrupts) -> None:
    """Between two steps of the start-up: a stop requested so far ends the command here."""
    if interrupts.requested.is_set():
        raise KeyboardInterrupt


def _run(args: argparse.Namespace, interrupts: Interrupts) -> int:
    from hil.bus.transport import resolve_bus
    from hil.rundir.prepare import prepare_run_dir
    from hil.rundir.schema import RunDir
    from hil.rundir.summary import summary_table
    from hil.runs.orchestrator import check_run, run_hil
    from hil.sweep.point import scenario_warnings

    _unless_stopped(interrupts)
    scenario = load_scenario(args)
    bus = resolve_bus(args.bus)
    check_run(scenario, bus)  # refused before --out is touched: a bitrate too low, ...
    _unless_stopped(interrupts)
    prepare_run_dir(args.out)
    for line in scenario_warnings(scenario):  # after any error: that stays one line
        print(f"WARNING: {line}", file=sys.stderr)
    print(f"bus: {bus.name}" + (" (in a private network namespace)" if bus.private_netns else "")
          + f", mode: {args.mode}", file=sys.stderr)
    result = run_hil(scenario, bus, args.mode, args.out,
                     progress=ProgressBar(f"{args.mode} {scenario.name}"),
                     record=not args.no_recording, interrupts=interrupts)
    _stop_signals(signal.SIG_IGN)  # the outcome is written: a signal now would belie it
    print(summary_table(result.summary))
    rd = RunDir(result.out)  # an interrupted run may not have got as far as some of them
    wrote = [p.name for p in (rd.summary, rd.signals, rd.frames) if p.exists()]
    wrote += [p.name for p in rd.recordings()]  # the nodes' files: one recording
    print(f"wrote {result.out}/{', '.join(wrote)}")
    return _outcome_exit(result.summary["run"])


def _outcome_exit(run_section: dict) -> int:
    """The exit code of a run's outcome; anything but completed says so on stderr."""
    from hil.control.supervisor import EXIT_CODES

    if run_section["outcome"] == "recovered":  # whole, but not clean: said, as no error
        print(f"recovered: {run_section['reason']}", file=sys.stderr)
    elif run_section["outcome"] != "completed":
        print(f"error: {run_section['outcome']}: {run_section['reason']}", file=sys.stderr)
    return EXIT_CODES[run_section["outcome"]]
