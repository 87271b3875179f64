"""A plant FMU that does not fit is refused at load: one problem per line, all at once,
exit 2 from the CLI. The FMUs are the project's crane with its model description edited
(so each problem comes alone), and a bouncing ball exported with PythonFMU."""

from __future__ import annotations

import re
import zipfile
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from plant_makers import BOUNCING_BALL, export
from hil import cli
from hil.config.scenario import load_scenario
from hil.errors import ConfigError
from hil.paths import CONFIGS
from hil.plant.fmu import check_plant, open_plant
from hil.runs.mil import run_mil

PERIOD_S = 1e-3


def edited(crane_fmu: Path, out: Path, edit=None, drop=()) -> Path:
    """A copy of the crane FMU, its modelDescription.xml passed through ``edit``, the
    members starting with one of ``drop`` left out."""
    with zipfile.ZipFile(crane_fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            if item.filename.startswith(tuple(drop)):
                continue
            data = src.read(item)
            if item.filename == "modelDescription.xml" and edit is not None:
                data = edit(data.decode()).encode()
            dst.writestr(item, data)
    return out


def problems_of(fmu: Path, variables=None, start_values=None) -> list[str]:
    with pytest.raises(ConfigError) as e:
        check_plant(fmu, variables or {}, start_values or {}, PERIOD_S)
    return e.value.problems


def test_the_projects_crane_passes_under_the_benchs_names(crane_fmu):
    resolved = check_plant(crane_fmu, {}, {"M": 3.0}, PERIOD_S)
    assert resolved.fmi_version == 2 and resolved.roles["force"] == "force"


def test_a_missing_variable(crane_fmu):
    assert problems_of(crane_fmu, {"force": "F"}) == [
        "no variable 'F': the bench writes force (trolley driving force) there; map it in "
        "plant.variables"]


def test_wrong_causality_variability_and_type_each_named(crane_fmu):
    assert problems_of(crane_fmu, {"x": "x0", "force": "coriolis_form"}) == [
        "'coriolis_form' (force, trolley driving force) has causality 'parameter', must be "
        "'input'",
        "'coriolis_form' (force, trolley driving force) has variability 'fixed', must be "
        "continuous or discrete",
        "'coriolis_form' (force, trolley driving force) is of type Integer, must be Real",
        "'x0' (x, trolley position) has causality 'parameter', must be 'output'",
        "'x0' (x, trolley position) has variability 'fixed', must be continuous or discrete"]


def test_an_unknown_role_and_bad_start_values(crane_fmu):
    assert problems_of(crane_fmu, {"speed": "x_dot"}, {"mass": 1.0, "x": 2.0, "x_dot": 0.0}) \
        == ["plant.variables: 'speed' is no role of the bench (roles: force, eta_x, eta_phi, "
            "payload_mass, x, phi, x_dot, phi_dot)",
            "plant.start_values: no variable 'mass' in the FMU",
            "plant.start_values: 'x' is the bench's x, set by the bench",
            "plant.start_values: 'x_dot' is the bench's x_dot, set by the bench"]


def test_a_unit_of_other_scale_is_refused_one_of_the_same_base_units_is_not(crane_fmu,
                                                                            tmp_path):
    def units(xml: str) -> str:
        xml = xml.replace('<Unit name="m"><BaseUnit m="1"/></Unit>',
                          '<Unit name="m"><BaseUnit m="1"/></Unit>'
                          '<Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit>'
                          '<Unit name="newton"><BaseUnit kg="1" m="1" s="-2"/></Unit>')
        xml = re.sub(r'(name="x" valueReference="18".*?<Real unit=)"m"', r'\1"mm"', xml,
                     flags=re.S)
        return re.sub(r'(name="force" .*?<Real start="0" unit=)"N"', r'\1"newton"', xml,
                      flags=re.S)
    fmu = edited(crane_fmu, tmp_path / "units.fmu", units)
    assert problems_of(fmu) == [
        "'x' (x) is in 'mm'; the bench's x is in 'm' (declare 'm' or a unit of the same SI "
        "base units)"]


def test_no_co_simulation_interface(crane_fmu, tmp_path):
    fmu = edited(crane_fmu, tmp_path / "me.fmu", lambda xml: re.sub(
        r"<CoSimulation.*?</CoSimulation>",
        '<ModelExchange modelIdentifier="crane"/>', xml, flags=re.S))
    assert problems_of(fmu) == [
        "no co-simulation interface (the FMU has modelExchange; the bench steps the plant "
        "with doStep)"]


def test_no_binary_and_no_sources(crane_fmu, tmp_path):
    fmu = edited(crane_fmu, tmp_path / "bare.fmu", drop=("binaries/", "sources/"))
    assert problems_of(fmu) == [
        "no binary for this platform (binaries/linux64/crane.so) and no sources to build one "
        "from"]


def test_a_fixed_communication_step_other_than_the_period(crane_fmu, tmp_path):
    fmu = edited(crane_fmu, tmp_path / "fixed.fmu", lambda xml: xml.replace(
        'canHandleVariableCommunicationStepSize="true"',
        'canHandleVariableCommunicationStepSize="false"').replace(
        'stepSize="0.001"', 'stepSize="0.002"'))
    assert problems_of(fmu) == [
        "the FMU cannot vary its communication step and declares 0.002 s; the control "
        "period is 0.001 s"]


def test_a_step_the_fmu_refuses_when_tried(crane_fmu):
    """h_max = 1e-12 s asks for 1e9 substeps of a 1 ms step: the crane refuses it."""
    sc = load_scenario(CONFIGS / "paper_fig3.yaml")
    sc = replace(sc, plant=replace(sc.plant, fmu=str(crane_fmu),
                                   start_values={"h_max": 1e-12}))
    with pytest.raises(ConfigError) as e:
        open_plant(sc, crane_fmu)
    (problem,) = e.value.problems
    assert problem.startswith("refuses a step of the control period (0.001 s): fmi2DoStep "
                              "failed from t = 0.000000 s")


def test_a_bouncing_ball_has_no_force_input(tmp_path):
    ball = export(BOUNCING_BALL, "bouncing_ball", tmp_path / "ball")
    assert problems_of(ball) == [
        "no variable 'force': the bench writes force (trolley driving force) there; map it "
        "in plant.variables",
        "no variable 'x': the bench reads x (trolley position) there; map it in "
        "plant.variables",
        "no variable 'phi': the bench reads phi (rope angle) there; map it in "
        "plant.variables"]


def test_the_cli_exits_2_with_every_problem(crane_fmu, tmp_path, capsys):
    data = yaml.safe_load((CONFIGS / "paper_fig3.yaml").read_text())
    data["plant"] = {"fmu": str(crane_fmu), "variables": {"force": "F", "x": "x0"}}
    config = tmp_path / "own.yaml"
    config.write_text(yaml.safe_dump(data))
    code = cli.main(["mil", str(config), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2
    assert "3 problem(s)" in err and "no variable 'F'" in err and "'x0' (x," in err


def test_a_source_only_fmu_is_built_at_load(crane_fmu, tmp_path):
    """The crane without its binary: fmpy builds it from sources/ (cmake), and it runs the
    scenario exactly as the binary gcc built."""
    pytest.importorskip("fmpy.build")
    import shutil
    if shutil.which("cmake") is None:
        pytest.skip("fmpy's build needs cmake")
    fmu = edited(crane_fmu, tmp_path / "source.fmu", drop=("binaries/",))
    sc = load_scenario(CONFIGS / "paper_fig3.yaml")
    sc = replace(sc, run=replace(sc.run, duration_s=0.5, settle_time_s=0.25))
    own = run_mil(sc, crane_fmu)
    source = run_mil(replace(sc, plant=replace(sc.plant, fmu=str(fmu),
                                               start_values=sc.plant.fmu_start_values())),
                     crane_fmu)
    assert source.signals["x"].tolist() == own.signals["x"].tolist()


def test_a_hil_run_refuses_the_plant_before_it_starts_anything(crane_fmu, tmp_path):
    from hil.bus.transport import resolve_bus
    from hil.runs.orchestrator import run_hil

    sc = load_scenario(CONFIGS / "paper_fig3.yaml")
    sc = replace(sc, plant=replace(sc.plant, fmu=str(crane_fmu), variables={"force": "F"}))
    with pytest.raises(ConfigError, match="no variable 'F'"):
        run_hil(sc, resolve_bus("virtual"), "lockstep", tmp_path / "run")
    assert not (tmp_path / "run").exists()


def _check(config: Path) -> tuple[int, str]:
    """``crane-hil plant check CONFIG`` through the CLI: (exit code, the error it gave)."""
    from hil.cli import build_parser

    args = build_parser().parse_args(["plant", "check", str(config)])
    try:
        return args.func(args), ""
    except ConfigError as exc:
        return 2, str(exc)


def test_plant_check_prints_the_map_and_what_is_missing(tmp_path, capsys):
    ball = export(BOUNCING_BALL, "bouncing_ball", tmp_path / "ball")
    config = tmp_path / "ball.yaml"
    config.write_text(yaml.safe_dump({"plant": {"fmu": str(ball), "variables": {"x": "h"}}}))
    code, error = _check(config)
    out = capsys.readouterr().out
    assert code == 2
    assert re.search(r"^force +-> +N +force +MISSING$", out, re.M), out
    assert re.search(r"^x +<- +m +h +output ", out, re.M)
    assert re.search(r"^x_dot +<- +m/s +x_dot +\(none: optional, left out\)$", out, re.M)
    assert re.search(r"^  v +output", out, re.M)  # the FMU's variable no role uses
    assert "no variable 'force'" in error and "no variable 'phi'" in error


def test_plant_check_of_the_projects_crane_fits(capsys):
    code, error = _check(CONFIGS / "paper_fig3.yaml")
    out = capsys.readouterr().out
    assert (code, error) == (0, "")
    assert "the plant fits the bench" in out and re.search(r"^  M +parameter", out, re.M)


def test_an_fmi3_plant_is_checked_the_same_way(tmp_path):
    from hil.plant.build import fmu_path

    crane3 = fmu_path(fmi_version=3)
    assert problems_of(crane3, {"force": "F", "x": "time"}) == [
        "no variable 'F': the bench writes force (trolley driving force) there; map it in "
        "plant.variables",
        "'time' (x, trolley position) has causality 'independent', must be 'output'",
        "'time' (x) is in 's'; the bench's x is in 'm' (declare 'm' or a unit of the same SI "
        "base units)"]
    bare = edited(crane3, tmp_path / "bare3.fmu", drop=("binaries/", "sources/"))
    assert problems_of(bare) == [
        "no binary for this platform (binaries/x86_64-linux/crane.so) and no sources to build "
        "one from"]


def test_an_array_variable_for_a_role_is_refused(tmp_path):
    from hil.plant.build import fmu_path

    crane3 = fmu_path(fmi_version=3)
    fmu = edited(crane3, tmp_path / "array.fmu", lambda xml: re.sub(
        r'(<Float64 name="force" [^>]*?)/>', r'\1><Dimension start="2"/></Float64>', xml,
        flags=re.S))
    assert problems_of(fmu) == [
        "'force' (force, trolley driving force) is an array, must be a scalar"]
