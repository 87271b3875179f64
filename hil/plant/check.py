"""What a plant FMU must provide, checked before a run: one problem per line, all at once.

``problems`` reads only the model description and the archive's file list (no binary is
loaded), so ``crane-hil plant check`` and every run report the same list. A plant that fails
raises ``ConfigError`` (exit 2, nothing is run). The roles are in ``hil.plant.roles``.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

from hil.plant.binding import PLATFORM
from hil.plant.roles import INPUT, ROLES, Role

REAL = {2: ("Real",), 3: ("Float64",)}
ROLE_VARIABILITY = ("continuous", "discrete")   # changes at every communication point
PARAMETER_CAUSALITY = ("parameter", "input")     # what plant.start_values may set
PARAMETER_VARIABILITY = ("fixed", "tunable", "continuous", "discrete")


@dataclass(frozen=True)
class Resolved:
    """A plant FMU that passed: the FMU name for each role it has, and its FMI version."""

    fmi_version: int
    roles: dict  # role name -> FMU variable name (the roles the FMU has)


def fmi_version_of(md) -> int:
    return 3 if str(md.fmiVersion).startswith("3") else 2


def _unit_problem(role: Role, var, md) -> str | None:
    unit = var.unit or (var.declaredType.unit if var.declaredType is not None else None)
    if not unit or unit == role.unit:
        return None
    defined = {u.name: u.baseUnit for u in md.unitDefinitions}
    base = defined.get(unit)
    if base is not None:
        exps = {k: getattr(base, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")}
        if ({k: v for k, v in exps.items() if v} == role.base and base.factor == 1.0
                and base.offset == 0.0):
            return None
    return (f"{var.name!r} ({role.name}) is in {unit!r}; the bench's {role.name} is in "
            f"{role.unit!r} (declare {role.unit!r} or a unit of the same SI base units)")


def _role_problems(role: Role, var, version: int, md) -> list[str]:
    where = f"{var.name!r} ({role.name}, {role.what})"
    out = []
    if var.causality != role.causality:
        out.append(f"{where} has causality {var.causality!r}, must be {role.causality!r}")
    if var.variability not in ROLE_VARIABILITY:
        out.append(f"{where} has variability {var.variability!r}, must be continuous or "
                   "discrete")
    if var.dimensions:
        out.append(f"{where} is an array, must be a scalar")
    if var.type not in REAL[version]:
        out.append(f"{where} is of type {var.type}, must be {REAL[version][0]}")
    elif (unit := _unit_problem(role, var, md)) is not None:
        out.append(unit)
    return out


def _map_problems(md, variables: dict, version: int) -> tuple[list[str], dict]:
    by_name = {v.name: v for v in md.modelVariables}
    known = [r.name for r in ROLES]
    problems = [f"plant.variables: {k!r} is no role of the bench (roles: {', '.join(known)})"
                for k in variables if k not in known]
    resolved = {}
    for role in ROLES:
        name = variables.get(role.name, role.name)
        var = by_name.get(name)
        if var is None:
            if role.required or role.name in variables:
                verb = "writes" if role.causality == INPUT else "reads"
                problems.append(f"no variable {name!r}: the bench {verb} {role.name} "
                                f"({role.what}) there; map it in plant.variables")
            continue
        problems += _role_problems(role, var, version, md)
        resolved[role.name] = name
    return problems, resolved


def _start_value_problems(md, start_values: dict, roles: dict) -> list[str]:
    by_name = {v.name: v for v in md.modelVariables}
    problems = []
    for name in start_values:
        var = by_name.get(name)
        if var is None:
            problems.append(f"plant.start_values: no variable {name!r} in the FMU")
        elif name in roles.values():
            problems.append(f"plant.start_values: {name!r} is the bench's "
                            f"{[r for r, n in roles.items() if n == name][0]}, set by the bench")
        elif (var.causality not in PARAMETER_CAUSALITY
              or var.variability not in PARAMETER_VARIABILITY):
            problems.append(f"plant.start_values: {name!r} has causality {var.causality!r}"
                            f" and variability {var.variability!r}; only a parameter (fixed or"
                            " tunable) or an input can be given a start value")
    return problems


def _binary_problems(fmu: Path, md, version: int) -> list[str]:
    ident = md.coSimulation.modelIdentifier
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
    if f"binaries/{PLATFORM[version]}/{ident}.so" in names:
        return []
    if md.buildConfigurations and any(n.startswith("sources/") for n in names):
        return []  # built from its sources at load (fmpy.build)
    return [f"no binary for this platform (binaries/{PLATFORM[version]}/{ident}.so) and no "
            "sources to build one from"]


def step_size_problems(md, period_s: float) -> list[str]:
    """A communication step the FMU says it cannot take (the trial step is in ``fmu``)."""
    cs = md.coSimulation
    fixed = cs.fixedInternalStepSize
    if fixed is not None and abs(period_s / fixed - round(period_s / fixed)) > 1e-9:
        return [f"the FMU's fixed internal step of {fixed:g} s does not divide the control "
                f"period of {period_s:g} s"]
    default = md.defaultExperiment.stepSize if md.defaultExperiment is not None else None
    if not cs.canHandleVariableCommunicationStepSize and default and \
            abs(float(default) - period_s) > 1e-12 * period_s:
        return [f"the FMU cannot vary its communication step and declares "
                f"{float(default):g} s; the control period is {period_s:g} s"]
    return []


def problems(fmu: Path, md, variables: dict, start_values: dict,
             period_s: float) -> tuple[list[str], Resolved]:
    """Everything wrong with ``fmu`` as the bench's plant, and the roles it resolves to."""
    version = fmi_version_of(md)
    if md.coSimulation is None:
        kinds = [k for k in ("modelExchange", "scheduledExecution") if getattr(md, k, None)]
        return [f"no co-simulation interface (the FMU has {', '.join(kinds) or 'none'}; the "
                "bench steps the plant with doStep)"], Resolved(version, {})
    out, roles = _map_problems(md, variables, version)
    out += _start_value_problems(md, start_values, roles)
    out += _binary_problems(fmu, md, version)
    out += step_size_problems(md, period_s)
    return out, Resolved(version, roles)


def describe(md, variables: dict) -> tuple[list[dict], list[dict]]:
    """For ``crane-hil plant check``: one row per role (the bench's name and unit, the FMU's
    name, and what the FMU declares for it, or None where it has no such variable), and the
    FMU's variables that no role uses."""
    by_name = {v.name: v for v in md.modelVariables}

    def declared(var) -> dict:
        unit = var.unit or (var.declaredType.unit if var.declaredType is not None else None)
        return {"causality": var.causality, "variability": var.variability,
                "type": var.type, "unit": unit or "", "start": var.start}
    roles, used = [], set()
    for role in ROLES:
        name = variables.get(role.name, role.name)
        var = by_name.get(name)
        used.add(name)
        roles.append({"role": role.name, "direction": role.causality, "unit": role.unit,
                      "required": role.required, "fmu_name": name,
                      "fmu": declared(var) if var is not None else None})
    others = [{"fmu_name": v.name, **declared(v)} for v in md.modelVariables
              if v.name not in used]
    return roles, others
