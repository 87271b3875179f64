"""``crane-hil bench``: the benchmarks, one alone (``hil.bench.WHICH.bench_WHICH``, imported
by name, only when asked for) or the whole suite; each prints a table and writes JSON."""

from __future__ import annotations

import argparse
from pathlib import Path

from hil.errors import CraneHilError

BENCHMARKS = ("mil", "hil", "codec", "recording", "faults", "sweep")


def add_parser(subparsers) -> None:
    bench = subparsers.add_parser("bench", help="benchmarks: print a table, write JSON; "
                                                "without a name, the whole suite and its "
                                                "targets")
    bench.add_argument("which", nargs="?", choices=BENCHMARKS,
                       help="one benchmark alone: mil: MIL cost per cycle vs the plant; hil: "
                            "real-time 60 s and lockstep over the UDP bus; codec: frame codec "
                            "vs cantools; recording: cost of recording on the loop thread; "
                            "faults: the fault wrapper per frame; sweep: sweep points per second "
                            "with 1 and 2 Ray workers (default: the whole suite)")
    bench.add_argument("--quick", action="store_true",
                       help="the suite with short runs and few repeats (a smoke test, about "
                            "a minute)")
    bench.add_argument("--only", metavar="PARTS",
                       help="the suite's parts named, comma-separated (mil, codec, faults, "
                            "recording, lockstep, realtime, hogs, wire), and their targets "
                            "only; e.g. --only hogs for the 1 kHz row beside two CPU hogs")
    bench.add_argument("--out", type=Path, help="JSON file (default bench/suite.json, or "
                                                "bench/WHICH.json)")
    bench.add_argument("--against", metavar="REV",
                       help="hil only: also run the benchmark of git commit REV (from a "
                            "temporary worktree), alternating with this checkout's, and print "
                            "each figure's ratio; exit 1 if one is over 10 %% worse")
    bench.add_argument("--rounds", type=int, default=3,
                       help="with --against: runs of each (default 3); medians are compared")
    bench.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import importlib

    if args.which is None:
        from hil.bench.suite import run_suite

        only = tuple(p.strip() for p in args.only.split(",")) if args.only else None
        run_suite(args.out or Path("bench") / "suite.json", quick=args.quick, only=only)
        return 0
    if args.only:
        raise CraneHilError("--only selects parts of the whole suite (crane-hil bench --only "
                            "...)")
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
    result = getattr(module, f"bench_{args.which}")(out)
    return 1 if isinstance(result, dict) and result.get("runs_completed") is False else 0
