"""The ``crane-hil`` command line.

Errors the project raises on purpose print as one ``error: ...`` line (exit 2 for a bad
config, 1 otherwise); ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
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
    from hil.fmu_build import build_fmu

    print(build_fmu(force=args.force))
    return 0


def _cmd_mil(args: argparse.Namespace) -> int:
    from hil.scenario import load_scenario

    scenario = load_scenario(args.config)  # validate before anything is built or run
    from hil.fmu_build import fmu_path
    from hil.mil import run_mil
    from hil.output import summary_table, write_run

    if args.controller:
        from dataclasses import replace

        scenario = replace(scenario, controller=replace(scenario.controller,
                                                        kind=args.controller))
    fmu = fmu_path()
    result = run_mil(scenario, fmu, progress=ProgressBar(f"mil {scenario.name}"))
    out = write_run(args.out, result.signals, result.summary)
    print(summary_table(result.summary))
    print(f"wrote {out / 'summary.json'} and {out / 'signals.csv'}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from hil import bench

    out = args.out or Path("bench") / f"{args.which}.json"
    {"mil": bench.bench_mil}[args.which](out)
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
    mil.add_argument("--controller", choices=("afsmc", "smc"),
                     help="override controller.kind of the config")
    mil.set_defaults(func=_cmd_mil)

    bench = sub.add_parser("bench", help="benchmarks: print a table, write JSON")
    bench.add_argument("which", choices=("mil",), help="mil: MIL cost per cycle vs the plant")
    bench.add_argument("--out", type=Path, help="JSON file (default bench/WHICH.json)")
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
