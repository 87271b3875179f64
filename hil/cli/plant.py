"""``crane-hil plant check SCENARIO``: the scenario's plant FMU next to the bench's roles.

Prints each role (what the bench writes or reads, in which unit), the FMU variable it maps
to and what the FMU declares for it, then the FMU's other variables (what ``plant.
start_values`` may set), then every problem ``hil.plant.check`` finds. Exit 0 when the plant
fits, 2 when it does not (as a run would refuse it).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers) -> None:
    plant = subparsers.add_parser("plant", help="the scenario's plant FMU")
    sub = plant.add_subparsers(dest="plant_command", required=True)
    check = sub.add_parser("check", help="the FMU's variables next to the bench's roles, and "
                           "what is missing (exit 2 if it does not fit)")
    check.add_argument("config", type=Path, help="scenario YAML naming plant.fmu (else the "
                       "project's crane)")
    check.set_defaults(func=run)


def _fmu_of(scenario) -> Path:
    if scenario.plant.fmu:
        return Path(scenario.plant.fmu)
    from hil.plant.build import fmu_path

    return fmu_path()


def _print_roles(roles: list[dict]) -> None:
    print(f"{'role':<13} {'':<3} {'unit':<6} {'FMU variable':<18} {'causality':<10} "
          f"{'variability':<11} {'type':<8} unit")
    for r in roles:
        arrow = "->" if r["direction"] == "input" else "<-"
        d = r["fmu"]
        found = (f"{d['causality']:<10} {d['variability'] or '':<11} {d['type']:<8} "
                 f"{d['unit']:<8}" if d is not None
                 else "MISSING" if r["required"] else "(none: optional, left out)")
        print(f"{r['role']:<13} {arrow:<3} {r['unit']:<6} {r['fmu_name']:<18} {found}".rstrip())


def run(args: argparse.Namespace) -> int:
    from fmpy import read_model_description

    from hil.config.scenario import load_scenario
    from hil.errors import ConfigError
    from hil.plant.check import describe, problems

    scenario = load_scenario(args.config)
    fmu, spec = _fmu_of(scenario), scenario.plant
    if not fmu.is_file():
        raise ConfigError("plant.fmu", [f"{fmu}: no such file"])
    md = read_model_description(str(fmu), validate=False)
    print(f"plant FMU {fmu}: FMI {md.fmiVersion}, {md.modelName!r}"
          f"{', by ' + md.generationTool if md.generationTool else ''}")
    roles, others = describe(md, dict(spec.variables))
    _print_roles(roles)
    if others:
        print("other variables (plant.start_values may set the parameters):")
        for v in others:
            start = "" if v["start"] is None else f" start {v['start']}"
            print(f"  {v['fmu_name']:<18} {v['causality']:<10} {v['variability'] or '':<11}"
                  f" {v['type']:<8} {v['unit']}{start}".rstrip())
    start_values = dict(spec.start_values) if spec.fmu else {}
    found, _ = problems(fmu, md, dict(spec.variables), start_values,
                        scenario.controller.period_s)
    if found:
        raise ConfigError(f"plant FMU {fmu}", found)
    print("the plant fits the bench")
    return 0
