"""``crane-hil view``: a run's recording in the Rerun viewer (native, or the web viewer)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers) -> None:
    view = subparsers.add_parser("view", help="open a run's recording in the Rerun viewer")
    view.add_argument("dir", type=Path, help="run directory")
    view.add_argument("--web", action="store_true",
                      help="serve the web viewer on 127.0.0.1 and print its address "
                           "(the default where there is no display)")
    view.add_argument("--port", type=int, default=9090, help="web viewer port (default 9090)")
    view.add_argument("--grpc-port", type=int, default=9876,
                      help="port of the gRPC server the web viewer reads the recording from "
                           "(default 9876)")
    view.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.recording.viewer import view

    return view(args.dir, web=args.web, web_port=args.port, grpc_port=args.grpc_port)
