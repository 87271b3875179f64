"""The bench's roles of a plant FMU's variables: what the drive writes and reads.

A plant FMU of any maker fits the bench when it has, for each required role, a variable of
the right causality, variability, type and unit (docs/plant_fmu.md). The scenario's
``plant.variables`` maps a role to the FMU's name; a role it does not list is looked for
under the bench's own name, and an optional role the FMU lacks is left out: no disturbance
input means the disturbances are not applied, no payload-mass input means the FMU keeps
its own mass, no velocity output means the plant derives the velocity from the positions.
"""

from __future__ import annotations

from dataclasses import dataclass

INPUT, OUTPUT = "input", "output"


@dataclass(frozen=True)
class Role:
    name: str
    causality: str     # what the FMU variable must be: input or output
    unit: str          # the bench's unit, as the crane FMU declares it
    base: dict         # the unit in SI base units (FMI's BaseUnit exponents)
    required: bool
    what: str


ROLES = (
    Role("force", INPUT, "N", {"kg": 1, "m": 1, "s": -2}, True, "trolley driving force"),
    Role("eta_x", INPUT, "N", {"kg": 1, "m": 1, "s": -2}, False, "disturbance, trolley row"),
    Role("eta_phi", INPUT, "N.m", {"kg": 1, "m": 2, "s": -2}, False, "disturbance, sway row"),
    Role("payload_mass", INPUT, "kg", {"kg": 1}, False, "payload mass"),
    Role("x", OUTPUT, "m", {"m": 1}, True, "trolley position"),
    Role("phi", OUTPUT, "rad", {"rad": 1}, True, "rope angle"),
    Role("x_dot", OUTPUT, "m/s", {"m": 1, "s": -1}, False, "trolley velocity"),
    Role("phi_dot", OUTPUT, "rad/s", {"rad": 1, "s": -1}, False, "sway rate"),
)
BY_NAME = {r.name: r for r in ROLES}
INPUTS = tuple(r.name for r in ROLES if r.causality == INPUT)
OUTPUTS = tuple(r.name for r in ROLES if r.causality == OUTPUT)


def fmu_names(variables: dict[str, str]) -> dict[str, str]:
    """Role -> the FMU's name for it, as ``plant.variables`` maps them (a role it does not
    list has the bench's own name): what a recording shows beside the role."""
    return {r.name: variables.get(r.name, r.name) for r in ROLES}
