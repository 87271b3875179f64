"""The ``crane-hil`` command line.

Errors the project raises on purpose print as one ``error: ...`` line (exit 2 for a bad
config, 1 otherwise); ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from hil.errors import ConfigError, CraneHilError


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


def _cmd_fmu_build(args: argparse.Namespace) -> int:
    from hil.plant.build import build_fmu

    print(build_fmu(force=args.force))
    return 0


def _load_scenario(args: argparse.Namespace, mil: bool = False):
    from dataclasses import replace

    from hil.config.scenario import load_scenario, memory_problems

    from hil.canopen.network import load_network

    scenario = load_scenario(args.config)
    if getattr(args, "fault", None):
        from hil.config.faults import parse_fault

        scenario = replace(scenario, faults=scenario.faults + tuple(map(parse_fault, args.fault)))
    if getattr(args, "controller", None):
        scenario = replace(scenario, controller=replace(scenario.controller,
                                                        kind=args.controller))
    if getattr(args, "network", None):
        scenario = replace(scenario, network=str(Path(args.network).resolve()))
    load_network(scenario.network)  # checked before anything runs
    if mil and (problems := memory_problems(scenario, mil=True)):
        raise ConfigError(str(args.config), problems)
    return scenario


def _cmd_mil(args: argparse.Namespace) -> int:
    scenario = _load_scenario(args, mil=True)  # validate before anything is built or run
    from hil.plant.build import fmu_path
    from hil.rundir.prepare import prepare_run_dir
    from hil.rundir.summary import summary_table
    from hil.runs.mil import run_mil, write_mil

    prepare_run_dir(args.out)

    fmu = fmu_path()
    result = run_mil(scenario, fmu, progress=ProgressBar(f"mil {scenario.name}"))
    rd = write_mil(args.out, result)
    print(summary_table(result.summary))
    print(f"wrote {rd.summary}, {rd.signals} and {rd.recording}")
    return 0


def _stop_signals(handler) -> None:
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, handler)


def _cmd_run(args: argparse.Namespace) -> int:
    # SIGTERM stops a run as Ctrl-C does (exit 130), also before the run handles both
    # itself (hil.runs.children.Interrupts: the summary then says interrupted)
    _stop_signals(signal.default_int_handler)
    from hil.bus.transport import resolve_bus
    from hil.rundir.prepare import prepare_run_dir
    from hil.rundir.schema import RunDir
    from hil.rundir.summary import summary_table
    from hil.runs.orchestrator import check_run, run_hil

    scenario = _load_scenario(args)
    bus = resolve_bus(args.bus)
    check_run(scenario, bus)  # refused before --out is touched: a bitrate too low, ...
    prepare_run_dir(args.out)
    print(f"bus: {bus.name}" + (" (in a private network namespace)" if bus.private_netns else "")
          + f", mode: {args.mode}", file=sys.stderr)
    result = run_hil(scenario, bus, args.mode, args.out,
                     progress=ProgressBar(f"{args.mode} {scenario.name}"),
                     record=not args.no_recording)
    _stop_signals(signal.SIG_IGN)  # the outcome is written: a signal now would belie it
    print(summary_table(result.summary))
    rd = RunDir(result.out)  # an interrupted run may not have got as far as some of them
    wrote = [p.name for p in (rd.summary, rd.signals, rd.frames, rd.recording) if p.exists()]
    print(f"wrote {result.out}/{', '.join(wrote)}")
    return _outcome_exit(result.summary["run"])


def _outcome_exit(run: dict) -> int:
    """The exit code of a run's outcome; anything but completed says so on stderr."""
    from hil.control.supervisor import EXIT_CODES

    if run["outcome"] != "completed":
        print(f"error: {run['outcome']}: {run['reason']}", file=sys.stderr)
    return EXIT_CODES[run["outcome"]]


def _cmd_drive(args: argparse.Namespace) -> int:
    from hil.runs.processes import drive_main
    from hil.bus.transport import resolve_bus
    from hil.rundir.prepare import prepare_run_dir

    scenario, bus = _load_scenario(args), resolve_bus(args.bus)
    prepare_run_dir(args.out, node="drive")
    return drive_main(scenario, bus, args.mode, args.out,
                      exit_on_disable=not args.keep_running, recording_id=args.recording_id,
                      record=not args.no_recording)


def _cmd_controller(args: argparse.Namespace) -> int:
    from hil.runs.processes import controller_main
    from hil.bus.transport import resolve_bus
    from hil.rundir.prepare import prepare_run_dir

    scenario, bus = _load_scenario(args), resolve_bus(args.bus)
    prepare_run_dir(args.out, node="controller")
    return controller_main(scenario, bus, args.mode, args.out,
                           recording_id=args.recording_id, record=not args.no_recording)


def _cmd_babble(args: argparse.Namespace) -> int:
    from hil.bus.transport import resolve_bus
    from hil.runs.processes import babble_main

    return babble_main(resolve_bus(args.bus), args.spec, args.t0)


def _cmd_log(args: argparse.Namespace) -> int:
    from hil.runs.processes import logger_main
    from hil.bus.transport import resolve_bus

    return logger_main(resolve_bus(args.bus), args.out)


def _cmd_probe(args: argparse.Namespace) -> int:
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


def _cmd_dbc(args: argparse.Namespace) -> int:
    from hil.canopen.dbc import dbc_text
    from hil.canopen.network import load_network

    text = dbc_text(load_network(args.network))
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from hil.report.write import write_report

    write_report(args.dirs, args.out)
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from hil.recording.viewer import view

    return view(args.dir, web=args.web, web_port=args.port, grpc_port=args.grpc_port)


def _cmd_soak(args: argparse.Namespace) -> int:
    from hil.runs.soak import run_soak

    result = run_soak(args.minutes, args.bus, args.out)
    return 1 if result["verdict"] == "fail" or result["soak"]["run_exit_code"] else 0


def _cmd_bench(args: argparse.Namespace) -> int:
    import importlib

    if args.which is None:
        from hil.bench.suite import run_suite

        run_suite(args.out or Path("bench") / "suite.json", quick=args.quick)
        return 0
    if args.quick:
        raise CraneHilError("--quick is for the whole suite (crane-hil bench --quick)")
    if args.against is not None:
        if args.which != "hil":
            raise CraneHilError("--against compares `crane-hil bench hil` only")
        from hil.bench.against import bench_against

        result = bench_against(args.against, args.out or Path("bench") / "hil_against.json",
                               rounds=args.rounds)
        return 0 if result["holds"] else 1
    out = args.out or Path("bench") / f"{args.which}.json"
    module = importlib.import_module(f"hil.bench.{args.which}")
    getattr(module, f"bench_{args.which}")(out)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="crane-hil", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="command", required=True)

    fmu = sub.add_parser("fmu", help="the plant FMU")
    fmu_sub = fmu.add_subparsers(dest="fmu_command", required=True)
    build = fmu_sub.add_parser("build", help="build the FMU from fmu/src (cached) and print its path")
    build.add_argument("--force", action="store_true", help="rebuild even if cached")
    build.set_defaults(func=_cmd_fmu_build)

    mil = sub.add_parser("mil", help="model-in-the-loop run: FMU and controller in one process")
    mil.add_argument("config", type=Path, help="scenario YAML, e.g. configs/paper_fig4.yaml")
    mil.add_argument("--out", type=Path, required=True, help="run directory to write")
    mil.add_argument("--network", help="CANopen network file (default: the scenario's network, configs/canopen/crane.yaml)")
    mil.add_argument("--controller", choices=("afsmc", "smc"),
                     help="override controller.kind of the config")
    mil.set_defaults(func=_cmd_mil)

    bus_help = ("bus: a name in configs/bus (virtual, udp_multicast, socketcan, can0) or a YAML "
                "path; default vcan0 if it exists, else udp_multicast in a private namespace")
    run = sub.add_parser("run", help="HIL run over CAN: drive and controller processes")
    run.add_argument("config", type=Path, help="scenario YAML")
    run.add_argument("--out", type=Path, required=True, help="run directory to write")
    run.add_argument("--bus", help=bus_help)
    run.add_argument("--mode", choices=("lockstep", "realtime"), default="realtime",
                     help="realtime: SYNC every period of wall time (default); lockstep: "
                          "deterministic, as fast as the bus allows")
    run.add_argument("--fault", action="append", metavar="KIND:KEY=VALUE,...",
                     help="inject a fault (repeatable), e.g. drop:ids=0x181,probability=0.01; "
                          "see docs/faults.md")
    run.add_argument("--network", help="CANopen network file (default: the scenario's network, configs/canopen/crane.yaml)")
    run.add_argument("--controller", choices=("afsmc", "smc"),
                     help="override controller.kind of the config")
    run.add_argument("--no-recording", action="store_true",
                     help="write no Rerun recording (to measure what recording costs)")
    run.set_defaults(func=_cmd_run)

    for name, func, what in (("drive", _cmd_drive, "the simulated drive and encoder alone"),
                             ("controller", _cmd_controller, "the controller (master) alone")):
        node = sub.add_parser(name, help=f"{what}, on a bus (standalone)")
        node.add_argument("config", type=Path, help="scenario YAML")
        node.add_argument("--bus", help=bus_help)
        node.add_argument("--mode", choices=("lockstep", "realtime"), default="realtime")
        node.add_argument("--out", type=Path, default=Path("."),
                          help=f"directory for {name}.arrow, its events and counters "
                               "(default .)")
        node.add_argument("--recording-id", help="Rerun recording id to share with the other "
                          "side (default: a new one); writes DIR/" + name + ".rrd")
        node.add_argument("--no-recording", action="store_true", help="write no Rerun file")
        node.add_argument("--fault", action="append", metavar="KIND:KEY=VALUE,...",
                          help="inject a fault on this node's bus (repeatable)")
        node.add_argument("--network", help="CANopen network file (default: the scenario's network, configs/canopen/crane.yaml)")
        if name == "drive":
            node.add_argument("--keep-running", action="store_true",
                              help="do not exit when the master stops the drive (Quick stop, then "
                                   "Disable voltage)")
        else:
            node.add_argument("--controller", choices=("afsmc", "smc"))
        node.set_defaults(func=func)

    probe = sub.add_parser("probe", help="the CANopen nodes on a bus: identity, device type, "
                                         "drive modes, PDO mapping (run it first)")
    probe.add_argument("--bus", help=bus_help)
    probe.add_argument("--node", type=int, help="only this node id")
    probe.add_argument("--listen", type=float, default=1.0,
                       help="seconds to wait for answers (default 1)")
    probe.set_defaults(func=_cmd_probe)

    dbc = sub.add_parser("dbc", help="the DBC of a network file (configs/crane.dbc is the "
                                     "default network's)")
    dbc.add_argument("--network", default="canopen/crane.yaml",
                     help="network file (default configs/canopen/crane.yaml)")
    dbc.add_argument("--out", type=Path, help="file to write (default: standard output)")
    dbc.set_defaults(func=_cmd_dbc)

    babble = sub.add_parser("babble", help="a babbling node (a babble fault of a run; the "
                                           "orchestrator starts it)")
    babble.add_argument("--bus", help=bus_help)
    babble.add_argument("--spec", required=True, help="the babble fault, as JSON")
    babble.add_argument("--t0", type=float,
                        help="the run's time zero on the monotonic clock (default: read from "
                             "the first line of stdin, after it is ready)")
    babble.set_defaults(func=_cmd_babble)

    log = sub.add_parser("log", help="log every frame on a bus to a BLF file until SIGINT")
    log.add_argument("--bus", help=bus_help)
    log.add_argument("--out", type=Path, required=True, help="BLF file")
    log.set_defaults(func=_cmd_log)

    report = sub.add_parser("report", help="PNG figures (paper Fig. 3-5, timing, controller "
                                           "comparison) of run directories")
    report.add_argument("dirs", nargs="+", type=Path, help="run directories")
    report.add_argument("--out", type=Path,
                        help="directory for the figures (default: FIRST_DIR/report)")
    report.set_defaults(func=_cmd_report)

    view = sub.add_parser("view", help="open DIR/recording.rrd in the Rerun viewer")
    view.add_argument("dir", type=Path, help="run directory")
    view.add_argument("--web", action="store_true",
                      help="serve the web viewer on 127.0.0.1 and print its address "
                           "(the default where there is no display)")
    view.add_argument("--port", type=int, default=9090, help="web viewer port (default 9090)")
    view.add_argument("--grpc-port", type=int, default=9876,
                      help="port of the gRPC server the web viewer reads the recording from "
                           "(default 9876)")
    view.set_defaults(func=_cmd_view)

    soak = sub.add_parser("soak", help="real-time run of M minutes at 1 kHz: RSS of every "
                                       "process, CPU steal; table + DIR/soak.json")
    soak.add_argument("--minutes", type=float, required=True, help="length of the run")
    soak.add_argument("--bus", help=bus_help)
    soak.add_argument("--out", type=Path, default=Path("runs/soak"),
                      help="directory (default runs/soak): soak.json, scenario.yaml, run/")
    soak.set_defaults(func=_cmd_soak)

    bench = sub.add_parser("bench", help="benchmarks: print a table, write JSON; without a "
                                         "name, the whole suite and its targets")
    bench.add_argument("which", nargs="?", choices=("mil", "hil", "codec", "recording", "faults"),
                       help="one benchmark alone: mil: MIL cost per cycle vs the plant; hil: "
                            "real-time 60 s and lockstep over the UDP bus; codec: frame codec "
                            "vs cantools; recording: cost of recording on the loop thread; "
                            "faults: the fault wrapper per frame (default: the whole suite)")
    bench.add_argument("--quick", action="store_true",
                       help="the suite with short runs and few repeats (a smoke test, about "
                            "a minute)")
    bench.add_argument("--out", type=Path, help="JSON file (default bench/suite.json, or "
                                                "bench/WHICH.json)")
    bench.add_argument("--against", metavar="REV",
                       help="hil only: also run the benchmark of git commit REV (from a "
                            "temporary worktree), alternating with this checkout's, and print "
                            "each figure's ratio; exit 1 if one is over 10 %% worse")
    bench.add_argument("--rounds", type=int, default=3,
                       help="with --against: runs of each (default 3); medians are compared")
    bench.set_defaults(func=_cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except CraneHilError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
