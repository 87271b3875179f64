"""The ``crane-hil`` command line.

Errors the project raises on purpose print as one ``error: ...`` line (exit 2 for a bad
config, 1 otherwise); ``--debug`` shows the traceback.

Each command is a module of this package with two functions, ``add_parser(subparsers)`` and
``run(args) -> int`` (cantools' ``subparsers/`` is the model); ``COMMANDS`` lists them in
the order ``--help`` shows them. A command module imports what its command needs inside
``run``, so that a command loads only its own libraries (``crane-hil view`` no FMU, the node
processes no plotting).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings

from hil.cli import (babble, bench, controller, dbc, drive, fmu, log, mil, network, plant,
                     probe, report, run, soak, sweep, view)
from hil.errors import ConfigError, CraneHilError

COMMANDS = (fmu, plant, mil, run, drive, controller, probe, dbc, network, babble, log, report,
            view, soak, sweep, bench)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="crane-hil", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return p


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A project warning (``ConfigWarning``) as one ``warning: ...`` line on stderr."""
    print(f"warning: {message}", file=sys.stderr if file is None else file)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    with warnings.catch_warnings():  # the caller's warning display back on return
        if not args.debug:
            warnings.showwarning = _one_line_warning
        return _run(args)


def _tell_parent(error: str) -> None:
    """A process of a run also says its error on stdout, which its orchestrator reads: its
    stderr file may be on the disk the run filled."""
    from hil.runs.processes import PARENT_ENV

    if os.environ.get(PARENT_ENV):
        print(json.dumps({"error": error}), flush=True)


def _run(args: argparse.Namespace) -> int:
    """The command's ``run``; an error the project raises on purpose as one line."""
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
        _tell_parent(str(exc))  # first: a write to a full disk's stderr file fails
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
