"""``crane-hil sweep SWEEP.yaml --out DIR``: a family of scenarios on Ray (``hil.sweep``)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep", help="run a sweep's points (MIL, or lockstep HIL) on Ray into DIR/results.parquet")
    p.add_argument("config", type=Path, help="sweep YAML, e.g. configs/sweeps/smoke.yaml")
    p.add_argument("--out", type=Path, required=True,
                   help="sweep directory: results.parquet, sweep.json, points/ (a rerun skips "
                        "the points done)")
    p.add_argument("--workers", type=int, default=None,
                   help="points in flight at once (default: every CPU of the Ray cluster; a "
                        "local Ray gets this many CPUs)")
    p.add_argument("--address", default=None,
                   help="an existing Ray cluster (ray://host:10001, host:6379 or auto); "
                        "default: a local Ray")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.errors import CraneHilError
    from hil.runs.children import Interrupts
    from hil.sweep.runner import run_sweep
    from hil.sweep.spec import load_sweep

    if args.workers is not None and args.workers < 1:
        raise CraneHilError(f"--workers (={args.workers}) must be >= 1")
    sweep = load_sweep(args.config)  # every point checked before Ray starts
    # SIGTERM ends it as Ctrl-C does, and neither raises where it lands (see ``run``): the
    # sweep looks at the stop between its steps; the handlers are given back at the end
    with Interrupts() as interrupts:
        result = run_sweep(sweep, args.out, workers=args.workers, address=args.address,
                           stop=interrupts.requested)
    print(f"sweep {sweep.name}: {len(sweep.points)} points, {result.ran} run now, "
          f"{result.kept} kept from before, {result.errors} failed, on {result.nodes} "
          f"node(s) in {result.wall_s:.1f} s")
    print(f"wrote {args.out / 'results.parquet'}")
    if result.interrupted:
        print("interrupted: the rows finished are kept; rerun the sweep to finish it")
        return 130
    return 1 if result.errors else 0
