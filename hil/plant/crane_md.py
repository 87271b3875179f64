"""The crane FMU's variables, written once, and the model descriptions made from them.

``VARIABLES`` is the interface of the crane FMU (fmu/): ``fmi2_xml`` writes it as the FMI 2.0
``fmu/modelDescription.xml``, ``fmi3_xml`` as the FMI 3.0 ``fmu/fmi3/modelDescription.xml``
(with ``build_description_xml``, the FMI 3.0 ``sources/buildDescription.xml`` that tells
``fmpy compile`` what to build). The three files are committed, so the FMU build and any
reader see them as they are; tests/test_fmu3.py checks they equal what this module writes,
and ``python -m hil.plant.crane_md`` rewrites them after an edit here. The value references
are the enum of fmu/src/config.h (tests/test_fmu.py checks both ways).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

GUID = "{dadc1363-c584-420f-bc90-641bad2cf032}"  # INSTANTIATION_TOKEN of fmu/src/config.h
MODEL = "crane"
DESCRIPTION = ("Gantry crane (trolley + pendulum payload), eq. (25), Lagrangian Coriolis term "
               "by default, tanh-smoothed Coulomb friction, fixed-step RK4")
TOOL = "crane-hil (hand-written C; model description from hil/plant/crane_md.py)"


@dataclass(frozen=True)
class Var:
    name: str
    causality: str
    start: str | None
    unit: str | None
    description: str
    integer: bool = False   # Integer (FMI 2.0) / Int32 (FMI 3.0); else Real / Float64
    extra: str = ""         # further attributes of the type element (min, max)


def _parameter(name, start, unit, description, **kw) -> Var:
    return Var(name, "parameter", start, unit, description, **kw)


# In value-reference order: vr = position (config.h); the FMI 3.0 time is vr 22.
VARIABLES = (
    _parameter("M", "2.70", "kg", "Trolley mass M, must be > 0"),
    _parameter("l", "0.795", "m", "Rope length l, must be > 0"),
    _parameter("g0", "9.8065", "m/s2", "Gravitational acceleration g0, must be >= 0"),
    _parameter("B_x", "0.17", "N.s/m", "Trolley viscous friction coefficient B_x, must be >= 0"),
    _parameter("B_phi", "0.04", "N.m.s/rad",
               "Sway viscous friction coefficient B_phi, must be >= 0"),
    _parameter("P_x", "0.90", "N", "Trolley Coulomb friction P_x (applied as P_x "
               "tanh(x_dot/v_eps)), must be >= 0"),
    _parameter("P_phi", "0.45", "N.m", "Sway Coulomb friction P_phi (applied as P_phi "
               "tanh(phi_dot/v_eps)), must be >= 0"),
    _parameter("v_eps", "1e-3", None, "Velocity scale of the smoothed sign(v) = "
               "tanh(v/v_eps), in m/s for x_dot and rad/s for phi_dot, must be > 0"),
    _parameter("coriolis_form", "0", None, "Coriolis term C of eq. (25): 0 = -m l sin(phi) "
               "phi_dot^2 (Euler-Lagrange), 1 = -m l sin(phi) x_dot phi_dot (as printed)",
               integer=True, extra=' min="0" max="1"'),
    _parameter("h_max", "1e-4", "s", "Largest RK4 substep; a step of h takes ceil(h/h_max) "
               "equal substeps, must be > 0"),
    _parameter("x0", "0", "m", "Initial trolley position"),
    _parameter("phi0", "0.2", "rad", "Initial sway angle"),
    _parameter("x_dot0", "0", "m/s", "Initial trolley velocity"),
    _parameter("phi_dot0", "0", "rad/s", "Initial sway rate"),
    Var("force", "input", "0", "N", "Trolley driving force u (F_x)"),
    Var("eta_x", "input", "0", "N", "Disturbance eta_x on the trolley row of eq. (25)"),
    Var("eta_phi", "input", "0", "N.m", "Disturbance eta_phi on the sway row of eq. (25)"),
    Var("payload_mass", "input", "2.24", "kg", "Payload mass m, must be > 0"),
    Var("x", "output", None, "m", "Trolley position"),
    Var("phi", "output", None, "rad", "Sway angle of the rope from the vertical"),
    Var("x_dot", "output", None, "m/s", "Trolley velocity"),
    Var("phi_dot", "output", None, "rad/s", "Sway rate"),
)
TIME_VR = len(VARIABLES)  # FMI 3.0 only: the independent variable
OUTPUTS = tuple(i for i, v in enumerate(VARIABLES) if v.causality == "output")
# each output starts at its parameter x0, phi0, x_dot0, phi_dot0 (vr 10..13)
INITIAL = {vr: 10 + k for k, vr in enumerate(OUTPUTS)}

UNITS = (("kg", 'kg="1"'), ("m", 'm="1"'), ("s", 's="1"'), ("rad", 'rad="1"'),
         ("m/s", 'm="1" s="-1"'), ("rad/s", 's="-1" rad="1"'), ("m/s2", 'm="1" s="-2"'),
         ("N", 'kg="1" m="1" s="-2"'), ("N.m", 'kg="1" m="2" s="-2"'),
         ("N.s/m", 'kg="1" s="-1"'), ("N.m.s/rad", 'kg="1" m="2" s="-1" rad="-1"'))
CATEGORIES = (("logEvents", "Lifecycle: instantiation, initialisation, reset (enabled by "
               "loggingOn / SetDebugLogging)"),
              ("logStatusError", "Why a call returned an error (always reported)"))


def _variability(v: Var) -> str:
    return "fixed" if v.causality == "parameter" else "continuous"


def _initial(v: Var) -> str:
    return {"parameter": ' initial="exact"', "output": ' initial="calculated"'}.get(
        v.causality, "")


def _common(version: str, token_attr: str) -> list[str]:
    units = [f'    <Unit name="{n}"><BaseUnit {b}/></Unit>' for n, b in UNITS]
    cats = [f'    <Category name="{n}" description={quoteattr(d)}/>' for n, d in CATEGORIES]
    return ['<?xml version="1.0" encoding="UTF-8"?>',
            f"<!-- Gantry-crane plant, eq. (25) of the AFSMC paper, as an FMI {version} "
            "Co-Simulation FMU. Written by hil/plant/crane_md.py: edit it there. -->",
            "<fmiModelDescription", f'  fmiVersion="{version}"', f'  modelName="{MODEL}"',
            f'  {token_attr}="{GUID}"', f"  description={quoteattr(DESCRIPTION)}",
            f"  generationTool={quoteattr(TOOL)}", '  variableNamingConvention="flat"'], \
        ["  <UnitDefinitions>", *units, "  </UnitDefinitions>", "", "  <LogCategories>",
         *cats, "  </LogCategories>", "",
         '  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.001"/>', ""]


def fmi2_xml() -> str:
    """fmu/modelDescription.xml: FMI 2.0, ScalarVariable elements, indices in ModelStructure."""
    head, tail = _common("2.0", "guid")
    lines = [*head, '  numberOfEventIndicators="0">', "",
             '  <CoSimulation modelIdentifier="crane" needsExecutionTool="false"',
             '    canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false"',
             '    maxOutputDerivativeOrder="0" canRunAsynchronuously="false"',
             '    canBeInstantiatedOnlyOncePerProcess="false" '
             'canNotUseMemoryManagementFunctions="false"',
             '    canGetAndSetFMUstate="false" canSerializeFMUstate="false"',
             '    providesDirectionalDerivative="false">',
             "    <SourceFiles>", '      <File name="model.c"/>', '      <File name="fmi2_cs.c"/>',
             "    </SourceFiles>", "  </CoSimulation>", "", *tail, "  <ModelVariables>"]
    for vr, v in enumerate(VARIABLES):
        kind = "Integer" if v.integer else "Real"
        attrs = (f' start="{v.start}"' if v.start is not None else "") + \
            (f' unit="{v.unit}"' if v.unit else "") + v.extra
        lines += [f'    <ScalarVariable name="{v.name}" valueReference="{vr}" '
                  f'causality="{v.causality}" variability="{_variability(v)}"{_initial(v)}',
                  f"                    description={quoteattr(v.description)}>",
                  f"      <{kind}{attrs}/>", "    </ScalarVariable>"]
    index = {vr: vr + 1 for vr in range(len(VARIABLES))}  # ModelStructure counts from 1
    lines += ["  </ModelVariables>", "", "  <ModelStructure>", "    <Outputs>",
              *(f'      <Unknown index="{index[o]}" dependencies=""/>' for o in OUTPUTS),
              "    </Outputs>", "    <InitialUnknowns>",
              *(f'      <Unknown index="{index[o]}" dependencies="{index[INITIAL[o]]}"/>'
                for o in OUTPUTS),
              "    </InitialUnknowns>", "  </ModelStructure>", "", "</fmiModelDescription>"]
    return "\n".join(lines) + "\n"


def fmi3_xml() -> str:
    """fmu/fmi3/modelDescription.xml: FMI 3.0, typed elements, value references in
    ModelStructure, the independent variable time."""
    head, tail = _common("3.0", "instantiationToken")
    lines = [*head[:-1], head[-1] + ">", "",
             '  <CoSimulation modelIdentifier="crane" needsExecutionTool="false"',
             '    canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="false"',
             '    canSerializeFMUState="false" providesDirectionalDerivatives="false"',
             '    providesAdjointDerivatives="false" providesPerElementDependencies="false"',
             '    canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0"',
             '    providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false"',
             '    canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false"',
             '    providesEvaluateDiscreteStates="false"/>', "", *tail, "  <ModelVariables>",
             f'    <Float64 name="time" valueReference="{TIME_VR}" causality="independent" '
             'variability="continuous" description="Simulation time" unit="s"/>']
    for vr, v in enumerate(VARIABLES):
        kind = "Int32" if v.integer else "Float64"
        attrs = (f' start="{v.start}"' if v.start is not None else "") + \
            (f' unit="{v.unit}"' if v.unit else "") + v.extra
        lines += [f'    <{kind} name="{v.name}" valueReference="{vr}" causality='
                  f'"{v.causality}" variability="{_variability(v)}"{_initial(v)}',
                  f"      description={quoteattr(v.description)}{attrs}/>"]
    lines += ["  </ModelVariables>", "", "  <ModelStructure>",
              *(f'    <Output valueReference="{o}" dependencies=""/>' for o in OUTPUTS),
              *(f'    <InitialUnknown valueReference="{o}" dependencies="{INITIAL[o]}"/>'
                for o in OUTPUTS),
              "  </ModelStructure>", "", "</fmiModelDescription>"]
    return "\n".join(lines) + "\n"


def build_description_xml(sources: tuple[str, ...]) -> str:
    """sources/buildDescription.xml of the FMI 3.0 FMU: the C files ``fmpy compile`` builds."""
    files = [f"      <SourceFile name={quoteattr(escape(s))}/>" for s in sources]
    return "\n".join(['<?xml version="1.0" encoding="UTF-8"?>',
                      '<fmiBuildDescription fmiVersion="3.0">',
                      f'  <BuildConfiguration modelIdentifier="{MODEL}">',
                      '    <SourceFileSet language="C99">', *files, "    </SourceFileSet>",
                      "  </BuildConfiguration>", "</fmiBuildDescription>"]) + "\n"


FMI3_SOURCES = ("model.c", "fmi3_cs.c")


def written() -> dict[str, str]:
    """Each generated file, by its path under fmu/, and its text."""
    return {"modelDescription.xml": fmi2_xml(), "fmi3/modelDescription.xml": fmi3_xml(),
            "fmi3/buildDescription.xml": build_description_xml(FMI3_SOURCES)}


def main(fmu_dir: Path) -> int:
    for name, text in written().items():
        (fmu_dir / name).parent.mkdir(parents=True, exist_ok=True)
        (fmu_dir / name).write_text(text)
        print(f"wrote {fmu_dir / name}")
    return 0


if __name__ == "__main__":
    from hil.paths import FMU_DIR

    sys.exit(main(FMU_DIR))
