"""Tests of the gantry-crane plant FMU (fmu/, eq. (25)) and of its build (hil/fmu_build.py).

The FMU is driven through fmpy's ``FMU2Slave`` exactly as the bench drives it: set the
four inputs, ``doStep``, read the four outputs. It is checked against

- fmpy's validator and ``simulate_fmu``;
- an independent model (tests/plant_oracle.py: Lagrangian derivation, scipy DOP853 at
  rtol 1e-11), with the same zero-order-hold inputs, to 1e-6 in x and phi over 10 s;
- energy conservation without friction, which also shows why the Euler-Lagrange
  Coriolis term is the default and the term printed in eq. (25) is not (docs/paper.md, printed error 2);
- its substep rule, error handling and a golden run (fmu/golden/crane_ref.csv,
  rewritten only by ``pytest --regen-golden``).
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Error,
    fmi2LastSuccessfulTime,
)
from fmpy.validation import validate_fmu

from hil.plant import build as fmu_build
from hil.errors import FmuBuildError
from plant_oracle import PlantParams, simulate_zoh

REPO = Path(__file__).resolve().parent.parent
GOLDEN_CSV = REPO / "fmu" / "golden" / "crane_ref.csv"
GOLDEN_COLUMNS = ("time", "x", "phi", "x_dot", "phi_dot")

INPUTS = ("force", "eta_x", "eta_phi", "payload_mass")
OUTPUTS = ("x", "phi", "x_dot", "phi_dot")
Y0 = (0.0, 0.2, 0.0, 0.0)  # docs/paper.md: (x0, phi0) = (0 m, 0.2 rad), at rest
M_PAYLOAD_KG = 2.24
NO_FRICTION = {"B_x": 0.0, "B_phi": 0.0, "P_x": 0.0, "P_phi": 0.0}


# --------------------------------------------------------------------------- helpers


class Crane:
    """One initialised instance of the crane FMU, addressed by variable name.

    Args:
        unzip_dir: extracted FMU.
        params: parameter values set in initialisation mode (int -> Integer).
        log: if given, the FMU's log messages are appended as (status, category, message).
    """

    def __init__(self, unzip_dir: Path, model_description, params: dict | None = None, log: list | None = None):
        md = model_description
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self._in = [self.vr[n] for n in INPUTS]
        self._out = [self.vr[n] for n in OUTPUTS]
        self.slave = FMU2Slave(
            guid=md.guid, unzipDirectory=str(unzip_dir),
            modelIdentifier=md.coSimulation.modelIdentifier, instanceName="crane_test",
        )
        callbacks = None
        if log is not None:
            # A plain ctypes logger, no fmpy.logging proxy (that one keeps a process-global
            # pointer). The FMU passes fully formatted messages with '%' escaped.
            def logger(env, name, status, category, message):
                log.append((status, category.decode(), message.decode().replace("%%", "%")))

            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(logger)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self._callbacks = callbacks  # keep the ctypes callbacks alive
        self.slave.instantiate(callbacks=callbacks)
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        for name, value in (params or {}).items():
            self.set(name, value)
        self.slave.exitInitializationMode()
        self.time_s = 0.0

    def set(self, name: str, value: float | int) -> None:
        if isinstance(value, int) and not isinstance(value, bool) and name == "coriolis_form":
            self.slave.setInteger([self.vr[name]], [value])
        else:
            self.slave.setReal([self.vr[name]], [float(value)])

    def get(self, name: str) -> float:
        return self.slave.getReal([self.vr[name]])[0]

    def set_inputs(self, u) -> None:
        self.slave.setReal(self._in, list(u))

    def step(self, h_s: float) -> None:
        self.slave.doStep(self.time_s, h_s)
        self.time_s += h_s

    def outputs(self) -> np.ndarray:
        return np.array(self.slave.getReal(self._out))

    def close(self) -> None:
        if self.slave is not None:
            self.slave.terminate()
            self.slave.freeInstance()
            self.slave = None


@pytest.fixture(scope="session")
def crane_dir(crane_fmu: Path, tmp_path_factory) -> Path:
    return Path(fmpy.extract(str(crane_fmu), unzipdir=str(tmp_path_factory.mktemp("crane_fmu"))))


@pytest.fixture(scope="session")
def model_description(crane_dir: Path):
    return read_model_description(str(crane_dir))


@pytest.fixture
def make_crane(crane_dir, model_description):
    """Factory of initialised Crane instances; all are freed after the test."""
    made: list[Crane] = []

    def make(params: dict | None = None, log: list | None = None) -> Crane:
        crane = Crane(crane_dir, model_description, params, log)
        made.append(crane)
        return crane

    yield make
    for crane in made:
        if crane.slave is not None:
            try:
                crane.close()
            except FMICallException:  # terminate refused (e.g. never stepped): just free
                crane.slave.freeInstance()
                crane.slave = None


def run_fmu(crane: Crane, h_s: float, inputs: np.ndarray) -> np.ndarray:
    """Step the FMU with ZOH inputs, row k on [t_k, t_k + h); returns outputs at t_0..t_N."""
    y = np.empty((len(inputs) + 1, 4))
    y[0] = crane.outputs()
    for k, u in enumerate(inputs):
        crane.set_inputs(u)
        crane.step(h_s)
        y[k + 1] = crane.outputs()
    return y


def window(t: np.ndarray, start_s: float, end_s: float) -> np.ndarray:
    """1.0 on [start, end), else 0.0; the 1e-9 s margin makes grid points on an edge unambiguous."""
    return ((t >= start_s - 1e-9) & (t < end_s - 1e-9)).astype(float)


def hold(t_s: np.ndarray, force=None, eta_x=None, eta_phi=None, payload_mass=None) -> np.ndarray:
    """ZOH input table for communication points t_s: row k = inputs sampled at t_k.

    Each argument is a vectorised function of time [s]; None means 0 (payload: 2.24 kg).
    """
    tk = t_s[:-1]
    zero = np.zeros_like(tk)
    return np.column_stack([
        force(tk) if force else zero,
        eta_x(tk) if eta_x else zero,
        eta_phi(tk) if eta_phi else zero,
        payload_mass(tk) if payload_mass else np.full_like(tk, M_PAYLOAD_KG),
    ])


def grid(h_s: float, t_end_s: float = 10.0) -> np.ndarray:
    n = int(math.floor(t_end_s / h_s + 1e-9))
    return np.arange(n + 1) * h_s


def energy_j(y: np.ndarray, m_kg: float = M_PAYLOAD_KG, M_kg: float = 2.70, l_m: float = 0.795,
             g0: float = 9.8065) -> np.ndarray:
    """Total energy T + V [J] of the crane along y (rows x, phi, x_dot, phi_dot)."""
    _, phi, x_d, phi_d = y.T
    return (0.5 * (M_kg + m_kg) * x_d**2 + m_kg * l_m * np.cos(phi) * x_d * phi_d
            + 0.5 * m_kg * l_m**2 * phi_d**2 - m_kg * g0 * l_m * np.cos(phi))


# Scenarios --------------------------------------------------------------------------

TWO_PI = 2.0 * math.pi


def force_steps_and_sines(t):
    """Force [N]: steps at 0.5, 2, 3, 7, 8.5 s and two sinusoids on [4, 7) s."""
    return (4.0 * window(t, 0.5, 2.0) - 6.0 * window(t, 2.0, 3.0) + 2.0 * window(t, 7.0, 8.5)
            + window(t, 4.0, 7.0) * (3.0 * np.sin(TWO_PI * 0.8 * t) + 1.5 * np.sin(TWO_PI * 3.1 * t)))


def eta_phi_pulse_sine(t):
    """Sway disturbance [N m]: 0.8 N m sinusoid at 1.3 Hz on [4, 7) s."""
    return 0.8 * np.sin(TWO_PI * 1.3 * t) * window(t, 4.0, 7.0)


def payload_changes(t):
    """Payload [kg]: 2.24, 0.5 from 3 s, 2.0 from 6 s (docs/paper.md: between 0.5 and 2.0 kg)."""
    return 2.24 - 1.74 * window(t, 3.0, 6.0) - 0.24 * window(t, 6.0, 1e9)


def force_steps(t):
    """Force [N]: +3 N on [1, 4.5) s, -3 N on [4.5, 7) s."""
    return 3.0 * window(t, 1.0, 4.5) - 3.0 * window(t, 4.5, 7.0)


def _case_free_swing(t):
    return hold(t)


def _case_force_profile(t):
    return hold(t, force=force_steps_and_sines, eta_x=lambda t: 0.5 * window(t, 1.0, 6.0), eta_phi=eta_phi_pulse_sine)


def _case_payload_change(t):
    return hold(t, force=force_steps, payload_mass=payload_changes)


def _case_non_multiple_step(t):
    return hold(t, force=lambda t: force_steps(t) + window(t, 4.0, 6.0) * 2.0 * np.sin(TWO_PI * 1.1 * t),
                payload_mass=payload_changes)


# id: (communication step [s], inputs, FMU parameters, oracle parameters)
ORACLE_CASES = {
    "free_swing": (1e-3, _case_free_swing, {}, PlantParams()),
    "force_profile": (1e-3, _case_force_profile, {}, PlantParams()),
    "payload_change": (1e-3, _case_payload_change, {}, PlantParams()),
    "non_multiple_step_1.23ms": (1.23e-3, _case_non_multiple_step, {}, PlantParams()),
    "printed_coriolis": (1e-3, _case_force_profile, {"coriolis_form": 1}, PlantParams(coriolis_form=1)),
}


def oracle_difference(make_crane, case: str) -> np.ndarray:
    """max |FMU - oracle| over 10 s for (x, phi, x_dot, phi_dot)."""
    h_s, case_inputs, fmu_params, oracle_params = ORACLE_CASES[case]
    t = grid(h_s)
    u = case_inputs(t)
    y_fmu = run_fmu(make_crane(fmu_params), h_s, u)
    y_ref = simulate_zoh(t, u, Y0, oracle_params)
    return np.max(np.abs(y_fmu - y_ref), axis=0)


# --------------------------------------------------------------------------- 1-2: fmpy


def test_validate_fmu_reports_no_problem(crane_fmu):
    assert validate_fmu(str(crane_fmu)) == []


def test_simulate_fmu_default_experiment(crane_fmu):
    result = fmpy.simulate_fmu(str(crane_fmu))
    assert {"x", "phi", "x_dot", "phi_dot"} <= set(result.dtype.names)
    assert result["time"][0] == 0.0
    assert result["time"][-1] == pytest.approx(10.0)
    assert result["phi"][0] == pytest.approx(0.2)
    assert np.all(np.isfinite(result["x"])) and np.all(np.isfinite(result["phi"]))
    assert np.max(np.abs(result["phi"][-50:])) < 0.1  # friction has damped the swing


def test_value_references_agree_with_config_h(model_description):
    config_h = (REPO / "fmu" / "src" / "config.h").read_text()
    enum = {name: int(vr) for name, vr in re.findall(r"\bvr_(\w+)\s*=\s*(\d+)", config_h)}
    count = enum.pop("count")
    xml = {v.name: v.valueReference for v in model_description.modelVariables}
    assert enum == xml
    assert count == len(xml)
    assert re.search(r'INSTANTIATION_TOKEN\s+"(\{[^"]+\})"', config_h).group(1) == model_description.guid


def test_start_values_agree_with_c_defaults(make_crane, model_description):
    crane = make_crane()
    for v in model_description.modelVariables:
        if v.start is None:
            continue
        if v.type == "Integer":
            assert crane.slave.getInteger([v.valueReference])[0] == int(v.start), v.name
        else:
            assert crane.get(v.name) == float(v.start), v.name
    np.testing.assert_array_equal(crane.outputs(), Y0)


def test_model_c_is_physics_only():
    for name in ("model.c", "model.h"):
        text = (REPO / "fmu" / "src" / name).read_text()
        includes = re.findall(r'#include\s+[<"]([^>"]+)[>"]', text)
        assert set(includes) <= {"math.h", "model.h"}, f"{name} includes {includes}"
        assert not re.search(r"\bfmi2[A-Z]\w*", text), f"{name} uses FMI identifiers"


# --------------------------------------------------------------------------- 3: oracle


@pytest.mark.parametrize("case", list(ORACLE_CASES))
def test_matches_independent_oracle(make_crane, case):
    diff = oracle_difference(make_crane, case)
    assert diff[0] <= 1e-6, f"x differs by {diff[0]:.3g} m"
    assert diff[1] <= 1e-6, f"phi differs by {diff[1]:.3g} rad"
    assert diff[2] <= 1e-5 and diff[3] <= 1e-5, f"velocities differ by {diff[2:]}"


# --------------------------------------------------------------------------- 4: energy


def _energy_drift(make_crane, coriolis_form: int) -> float:
    """max |E(t) - E(0)| / |E(0)| over 10 s without friction or inputs, from 0.2 rad."""
    t = grid(1e-3)
    y = run_fmu(make_crane({**NO_FRICTION, "coriolis_form": coriolis_form}), 1e-3, hold(t))
    e = energy_j(y)
    return float(np.max(np.abs(e - e[0])) / abs(e[0]))


def test_energy_conserved_with_lagrangian_coriolis(make_crane):
    assert _energy_drift(make_crane, coriolis_form=0) <= 1e-8


def test_printed_coriolis_term_does_not_conserve_energy(make_crane):
    """The term printed in eq. (25), -m l sin(phi) x_dot phi_dot, is not what Euler-Lagrange
    gives (-m l sin(phi) phi_dot^2): without friction it lets the energy wander by ~4e-4 of
    |E|, against ~1e-15 for the Lagrangian term. This is why coriolis_form=0 is the default."""
    lagrangian = _energy_drift(make_crane, coriolis_form=0)
    printed = _energy_drift(make_crane, coriolis_form=1)
    assert printed > 1e-5
    assert printed > 1e4 * max(lagrangian, 1e-16)


# --------------------------------------------------------------------------- 5: substeps


def _twin_runs(make_crane, params, big_h, small_h, n_small, n_macro=50):
    """Outputs after n_macro x doStep(big_h) and after n_macro x n_small x doStep(small_h)."""
    a, b = make_crane(params), make_crane(params)
    for crane in (a, b):
        crane.set_inputs((5.0, 0.0, 0.0, M_PAYLOAD_KG))
    for _ in range(n_macro):
        a.step(big_h)
        for _ in range(n_small):
            b.step(small_h)
    return a.outputs(), b.outputs()


def test_one_ms_step_is_ten_substeps_of_h_max(make_crane):
    one, ten = _twin_runs(make_crane, {"h_max": 1e-4}, 1e-3, 1e-4, 10)
    assert np.max(np.abs(one - ten)) <= 1e-15


def test_non_multiple_step_uses_ceil_equal_substeps(make_crane):
    # 1.5e-4 / 1e-4 -> 2 substeps of 0.75e-4
    one, two = _twin_runs(make_crane, {"h_max": 1e-4}, 1.5e-4, 0.75e-4, 2)
    assert np.max(np.abs(one - two)) <= 1e-15


def test_rounding_guard_does_not_add_a_substep(make_crane):
    """1.1 / 0.1 = 11.000000000000002 in floating point; the step must still take 11
    substeps, not 12. h_max = 0.1 s makes RK4 errors large enough to tell them apart."""
    params = {**NO_FRICTION, "h_max": 0.1}
    one, eleven = _twin_runs(make_crane, params, 1.1, 0.1, 11, n_macro=2)
    _, twelve = _twin_runs(make_crane, params, 1.1, 1.1 / 12, 12, n_macro=2)
    assert np.max(np.abs(one - eleven)) <= 1e-12
    assert np.max(np.abs(one - twelve)) > 1e-9


def test_time_accumulates(make_crane):
    crane = make_crane()
    for h in (1e-3, 1.23e-3, 0.5e-3):
        crane.step(h)
    assert crane.slave.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(2.73e-3, abs=1e-15)


# --------------------------------------------------------------------------- 6: errors


@pytest.mark.parametrize("name, value", [
    ("payload_mass", 0.0),
    ("payload_mass", -1.0),
    ("force", math.nan),
    ("eta_x", math.inf),
    ("eta_phi", -math.inf),
])
def test_invalid_input_is_rejected_and_changes_nothing(make_crane, name, value):
    log: list = []
    crane = make_crane(log=log)
    reference = make_crane()
    for c in (crane, reference):
        c.set_inputs((2.0, 0.1, 0.2, 1.5))
        c.step(1e-3)
    before = crane.outputs()

    with pytest.raises(FMICallException):
        crane.set(name, value)

    np.testing.assert_array_equal(crane.outputs(), before)
    assert [crane.get(n) for n in INPUTS] == [2.0, 0.1, 0.2, 1.5]
    assert any(status == fmi2Error and category == "logStatusError" and name in message
               for status, category, message in log), log
    # ... and the instance carries on as if the call had not been made
    crane.step(1e-3)
    reference.step(1e-3)
    np.testing.assert_array_equal(crane.outputs(), reference.outputs())


def test_set_real_is_all_or_nothing(make_crane):
    crane = make_crane()
    with pytest.raises(FMICallException):
        crane.slave.setReal([crane.vr["force"], crane.vr["payload_mass"]], [5.0, 0.0])
    assert crane.get("force") == 0.0
    assert crane.get("payload_mass") == M_PAYLOAD_KG


@pytest.mark.parametrize("name, value", [
    ("M", 0.0), ("l", 0.0), ("l", -0.5), ("v_eps", 0.0), ("h_max", 0.0), ("h_max", -1e-4),
    ("B_x", -0.1), ("x0", math.nan), ("phi0", math.inf), ("coriolis_form", 2),
])
def test_invalid_parameter_is_rejected(make_crane, name, value):
    crane = make_crane()
    crane.slave.reset()
    crane.slave.setupExperiment(startTime=0.0)
    crane.slave.enterInitializationMode()
    vr = crane.vr[name]
    before = crane.slave.getInteger([vr]) if name == "coriolis_form" else crane.slave.getReal([vr])
    with pytest.raises(FMICallException):
        crane.set(name, value)
    after = crane.slave.getInteger([vr]) if name == "coriolis_form" else crane.slave.getReal([vr])
    assert after == before
    crane.slave.exitInitializationMode()


def test_fixed_parameter_cannot_be_set_after_initialisation(make_crane):
    log: list = []
    crane = make_crane(log=log)
    with pytest.raises(FMICallException):
        crane.set("M", 3.0)
    with pytest.raises(FMICallException):
        crane.set("coriolis_form", 1)
    assert crane.get("M") == 2.70
    assert any("fixed parameter" in message for _, _, message in log)


def test_outputs_cannot_be_set(make_crane):
    crane = make_crane()
    with pytest.raises(FMICallException):
        crane.set("x", 1.0)


@pytest.mark.parametrize("h_s", [0.0, -1e-3, math.nan, math.inf])
def test_invalid_step_size_is_rejected(make_crane, h_s):
    crane = make_crane()
    before = crane.outputs()
    with pytest.raises(FMICallException):
        crane.slave.doStep(0.0, h_s)
    np.testing.assert_array_equal(crane.outputs(), before)
    assert crane.slave.getRealStatus(fmi2LastSuccessfulTime) == 0.0


def test_non_finite_state_is_an_error_and_keeps_the_state(make_crane):
    log: list = []
    crane = make_crane(log=log)
    crane.step(1e-3)
    before = crane.outputs()
    crane.set("force", 1.7e308)  # finite, but m l^2 u overflows inside eq. (25)
    with pytest.raises(FMICallException):
        crane.step(1e-3)
    np.testing.assert_array_equal(crane.outputs(), before)
    assert any("non-finite" in message for _, _, message in log)


def test_unsupported_capabilities_return_error(make_crane, model_description):
    cs = model_description.coSimulation
    assert not cs.canGetAndSetFMUstate and not cs.canSerializeFMUstate
    assert not cs.providesDirectionalDerivative
    crane = make_crane()
    with pytest.raises(FMICallException):
        crane.slave.getFMUstate()
    with pytest.raises(FMICallException):
        crane.slave.getDirectionalDerivative([crane.vr["x"]], [crane.vr["force"]], [1.0])


def test_reset_restores_defaults(make_crane, model_description):
    crane = make_crane({"phi0": 0.1, "M": 3.0, "coriolis_form": 1})
    crane.set_inputs((1.0, 0.0, 0.0, 0.7))
    crane.step(0.1)
    crane.slave.reset()
    start = {v.name: float(v.start) for v in model_description.modelVariables if v.start is not None}
    assert crane.get("M") == start["M"] and crane.get("phi0") == start["phi0"]
    assert crane.get("payload_mass") == start["payload_mass"]
    assert crane.slave.getInteger([crane.vr["coriolis_form"]]) == [0]
    crane.slave.setupExperiment(startTime=0.0)
    crane.slave.enterInitializationMode()
    crane.slave.exitInitializationMode()
    np.testing.assert_array_equal(crane.outputs(), Y0)


def test_debug_logging_categories(make_crane):
    log: list = []
    crane = make_crane(log=log)
    crane.slave.setDebugLogging(True, ["logEvents"])
    crane.slave.reset()
    assert any(category == "logEvents" and "fmi2Reset" in message for _, category, message in log), log
    with pytest.raises(FMICallException):
        crane.slave.setDebugLogging(True, ["logNoSuchCategory"])
    assert "logNoSuchCategory" in log[-1][2]


# --------------------------------------------------------------------------- 7: golden


def golden_run(make_crane) -> np.ndarray:
    """Scripted 10 s run, 1 ms steps, sampled every 10 ms: force steps plus a sinusoid,
    a sway disturbance and payload changes. Columns GOLDEN_COLUMNS."""
    h_s = 1e-3
    t = grid(h_s)
    u = hold(t, force=lambda t: force_steps(t) + window(t, 7.5, 10.0) * 2.0 * np.sin(TWO_PI * 0.5 * t),
             eta_phi=eta_phi_pulse_sine, payload_mass=payload_changes)
    y = run_fmu(make_crane(), h_s, u)
    return np.column_stack([t, y])[::10]


def test_golden_reference(make_crane, regen_golden):
    actual = golden_run(make_crane)
    if regen_golden:
        GOLDEN_CSV.parent.mkdir(parents=True, exist_ok=True)
        np.savetxt(GOLDEN_CSV, actual, delimiter=",", fmt="%.15g", header=",".join(GOLDEN_COLUMNS), comments="")
        pytest.skip(f"golden regenerated: {GOLDEN_CSV.relative_to(REPO)}")
    if not GOLDEN_CSV.is_file():
        pytest.fail(f"{GOLDEN_CSV.relative_to(REPO)} is missing; create it with pytest --regen-golden")
    with GOLDEN_CSV.open() as f:
        assert f.readline().strip() == ",".join(GOLDEN_COLUMNS)
    expected = np.loadtxt(GOLDEN_CSV, delimiter=",", skiprows=1)
    assert expected.shape == actual.shape
    np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-9)


# --------------------------------------------------------------------------- 8: build


def test_fmu_path_is_cached_and_force_rebuilds(crane_fmu, monkeypatch):
    first = fmu_build.fmu_path()
    stat_first = first.stat()

    def no_compile(*args, **kwargs):
        raise AssertionError("fmu_path() rebuilt although nothing changed")

    with monkeypatch.context() as m:
        m.setattr(fmu_build, "_compile", no_compile)
        second = fmu_build.fmu_path()
    stat_second = second.stat()
    assert second == first == crane_fmu
    assert (stat_second.st_ino, stat_second.st_mtime_ns) == (stat_first.st_ino, stat_first.st_mtime_ns)

    rebuilt = fmu_build.build_fmu(force=True)
    stat_rebuilt = rebuilt.stat()
    assert rebuilt == first
    assert stat_rebuilt.st_ino != stat_first.st_ino  # a new file, moved into place
    assert validate_fmu(str(rebuilt)) == []


def _private_sources(tmp_path: Path, monkeypatch) -> Path:
    """Point the builder at a copy of fmu/src and a private build directory."""
    src = tmp_path / "src"
    shutil.copytree(fmu_build.SRC_DIR, src)
    monkeypatch.setattr(fmu_build, "SRC_DIR", src)
    monkeypatch.setattr(fmu_build, "BUILD_DIR", tmp_path / "build")
    return src


def test_hash_follows_source_content(tmp_path, monkeypatch):
    original = fmu_build.content_hash()
    src = _private_sources(tmp_path, monkeypatch)
    assert fmu_build.content_hash() == original  # same content, other place
    with (src / "model.c").open("a") as f:
        f.write("/* edited */\n")
    assert fmu_build.content_hash() != original


def test_gcc_failure_raises_build_error_with_stderr(tmp_path, monkeypatch):
    src = _private_sources(tmp_path, monkeypatch)
    with (src / "model.c").open("a") as f:
        f.write("int this_is_not_c = ;\n")
    with pytest.raises(FmuBuildError, match="gcc failed") as info:
        fmu_build.build_fmu()
    assert "model.c" in str(info.value) and "error" in str(info.value)
    assert isinstance(info.value.__cause__, subprocess.CalledProcessError)
    assert not list((tmp_path / "build").glob("*.fmu"))


def test_missing_gcc_raises_build_error(tmp_path, monkeypatch):
    _private_sources(tmp_path, monkeypatch)
    monkeypatch.setattr(fmu_build, "GCC", "gcc-that-is-not-installed")
    with pytest.raises(FmuBuildError, match="not found"):
        fmu_build.build_fmu()


def test_fmu_archive_layout(crane_fmu):
    import zipfile

    names = set(zipfile.ZipFile(crane_fmu).namelist())
    assert names == {
        "modelDescription.xml", "binaries/linux64/crane.so",
        "sources/config.h", "sources/model.h", "sources/model.c", "sources/fmi2_cs.c",
        "sources/variables.h",
    }


def test_all_fmi2_functions_are_exported(crane_dir):
    header = (fmu_build.fmi_headers_dir() / "fmi2Functions.h").read_text()
    declared = set(re.findall(r"FMI2_Export\s+fmi2\w+TYPE\s+(fmi2\w+)\s*;", header))
    assert len(declared) == 44
    lib = ctypes.CDLL(str(crane_dir / "binaries" / "linux64" / "crane.so"))
    missing = sorted(name for name in declared if not hasattr(lib, name))
    assert missing == []
