"""The CLI's form: each command a module of ``hil/cli`` with exactly two public functions,
``add_parser(subparsers)`` and ``run(args)``, listed in ``hil.cli.COMMANDS`` (a command module
left out of the list would be no command)."""

import argparse
import inspect
from pathlib import Path

from hil import cli

NOT_COMMANDS = {"__init__", "__main__", "common"}  # the package, ``python -m``, shared options


def test_every_command_module_is_registered():
    modules = {p.stem for p in Path(cli.__file__).parent.glob("*.py")} - NOT_COMMANDS
    assert {m.__name__.rsplit(".", 1)[1] for m in cli.COMMANDS} == modules


def test_each_command_has_add_parser_and_run_only():
    for module in cli.COMMANDS:
        public = {name for name, obj in inspect.getmembers(module, inspect.isfunction)
                  if obj.__module__ == module.__name__ and not name.startswith("_")}
        assert public == {"add_parser", "run"}, module.__name__


def test_each_command_runs_its_own_run():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == [m.__name__.rsplit(".", 1)[1] for m in cli.COMMANDS]
    for module in cli.COMMANDS:
        name = module.__name__.rsplit(".", 1)[1]
        func = sub.choices[name].get_default("func")
        if func is None:  # a command with subcommands: ``fmu build``
            inner = next(a for a in sub.choices[name]._actions
                         if isinstance(a, argparse._SubParsersAction))
            func = next(iter(inner.choices.values())).get_default("func")
        assert func is module.run, name
