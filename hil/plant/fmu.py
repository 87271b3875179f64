"""A plant FMU (FMI 2.0 or 3.0 co-simulation) stepped once per control cycle.

fmpy instantiates, initialises and frees the FMU through its public API (``FMU2Slave``,
``FMU3Slave``); the loop's set-inputs, step and get-outputs go through ``hil.plant.binding``
with arrays allocated once. The bench talks to the plant by role (``hil.plant.roles``): the
project's crane has every role under the bench's names; a user's FMU maps them with
``plant.variables``. Any status other than OK/warning raises ``FmuError``.

``open_plant`` is what the runs call: the scenario says which FMU, and it is checked first
(``hil.plant.check``; ``ConfigError`` with every problem, then a trial step for a user's FMU).

An FMU is extracted into a temporary directory named after the process (``_extract``):
``close`` removes it, and so does the process's exit if nothing closed it (a node that
failed on its way); one that a killed process left (SIGKILL runs no exit handler) is removed
by the next plant opened on the machine, whose owner is gone.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from hil.errors import ConfigError, FmuError
from hil.plant.binding import WARNING, binary_path, loop_calls
from hil.plant.check import Resolved, fmi_version_of, problems
from hil.plant.roles import INPUTS, OUTPUTS, ROLES

_ALL_ROLES = {r.name: r.name for r in ROLES}
_CALLS = {2: ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep"),
          3: ("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep")}


EXTRACT_PREFIX = "crane-hil-fmu-"  # then the owner's pid, a dash, mkdtemp's random part


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _remove_orphans() -> None:
    """Removes the extracted FMUs of processes that are gone (a SIGKILL leaves them)."""
    for path in Path(tempfile.gettempdir()).glob(f"{EXTRACT_PREFIX}*"):
        pid = path.name[len(EXTRACT_PREFIX):].split("-", 1)[0]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            shutil.rmtree(path, ignore_errors=True)


def _extract(fmu_path: Path) -> str:
    """The FMU extracted into a directory of this process's own, removed at its exit at the
    latest (see the module docstring)."""
    _remove_orphans()
    unzip_dir = tempfile.mkdtemp(prefix=f"{EXTRACT_PREFIX}{os.getpid()}-")
    atexit.register(shutil.rmtree, unzip_dir, True)
    try:
        return extract(str(fmu_path), unzipdir=unzip_dir)
    except BaseException:
        shutil.rmtree(unzip_dir, ignore_errors=True)
        raise


def _slave(md, unzip_dir: str, version: int, library: Path):
    kind = FMU2Slave if version == 2 else FMU3Slave
    token = md.guid if version == 2 else md.instantiationToken
    return kind(guid=token, unzipDirectory=unzip_dir, libraryPath=str(library),
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName="crane")


class CranePlant:
    """One instance of a plant FMU; ``step`` advances it with the inputs held constant.

    ``roles``: the FMU's name for each role it has (default: the project's crane, every role
    under its own name). An input role it lacks is not written; without velocity outputs,
    ``outputs`` gives the backward difference of the positions over the last step (0 at the
    start), which is what the simulated drive reports as its velocity (0x606C)."""

    def __init__(self, fmu_path: str | Path, start_values: dict[str, float | int],
                 payload_mass_kg: float, start_time_s: float = 0.0,
                 roles: dict[str, str] | None = None):
        self.fmu_path = Path(fmu_path)
        md = read_model_description(str(self.fmu_path))
        self.fmi_version = fmi_version_of(md)
        self.roles = dict(_ALL_ROLES if roles is None else roles)
        self._vars = {v.name: v for v in md.modelVariables}
        self._unzipdir = _extract(self.fmu_path)
        self._instantiated = False
        try:
            library = self._library(md)
            self._fmu = _slave(md, self._unzipdir, self.fmi_version, library)
            self._initialise(start_values, payload_mass_kg, start_time_s)
            self._bind(library)
        except Exception as exc:
            self.close()
            if isinstance(exc, FmuError):
                raise
            raise FmuError(f"cannot initialise the plant FMU {self.fmu_path}: {exc}") from exc
        self.time_s = start_time_s

    def _library(self, md) -> Path:
        library = binary_path(self._unzipdir, self.fmi_version,
                              md.coSimulation.modelIdentifier)
        if not library.is_file():  # a source FMU (hil.plant.check let it through)
            from fmpy.build import build_platform_binary
            build_platform_binary(self._unzipdir)
        return library

    def _initialise(self, start_values, payload_mass_kg, start_time_s) -> None:
        fmu = self._fmu
        fmu.instantiate()
        self._instantiated = True
        payload = ({self.roles["payload_mass"]: payload_mass_kg}
                   if "payload_mass" in self.roles else {})
        if self.fmi_version == 2:
            fmu.setupExperiment(startTime=start_time_s)
            fmu.enterInitializationMode()
        else:
            fmu.enterInitializationMode(startTime=start_time_s)
        self.set_values({**start_values, **payload})
        fmu.exitInitializationMode()

    def _bind(self, library: Path) -> None:
        in_roles = tuple(r for r in INPUTS if r in self.roles)
        out_roles = tuple(r for r in OUTPUTS if r in self.roles)
        vr = [self._vars[self.roles[r]].valueReference for r in in_roles]
        out_vr = [self._vars[self.roles[r]].valueReference for r in out_roles]
        calls, self._in, self._out = loop_calls(library, self.fmi_version,
                                                self._fmu.component, vr, out_vr)
        self._set_real, self._get_real, self._do_step = (calls.set_real, calls.get_real,
                                                         calls.do_step)
        self._set_args, self._get_args = calls.set_args, calls.get_args
        self._step_tail, self._component = calls.step_tail, self._fmu.component
        # None: every role, in the order of INPUTS / OUTPUTS (the project's crane)
        self._pick = (None if in_roles == INPUTS
                      else tuple(INPUTS.index(r) for r in in_roles))
        # else where x, phi, x_dot and phi_dot are in the outputs (None: derived)
        self._x_at = (None if out_roles == OUTPUTS else tuple(
            out_roles.index(r) if r in out_roles else None for r in OUTPUTS))
        self._cur = None  # (t, x, phi, velocities) last read, when the FMU gives no velocity

    @property
    def slave(self):
        """fmpy's ``FMU2Slave`` or ``FMU3Slave`` of this instance (for ``crane-hil bench
        mil``, which times fmpy's own calls on it)."""
        return self._fmu

    def value_references(self) -> list[int]:
        """The value references of the roles the FMU has: inputs, then outputs, each in the
        order of ``hil.plant.roles``."""
        names = [r for r in (*INPUTS, *OUTPUTS) if r in self.roles]
        return [self._vars[self.roles[r]].valueReference for r in names]

    def set_values(self, values: dict[str, float | int]) -> None:
        """Sets variables by name through fmpy's normal API (set-up, not the hot path)."""
        for name, value in values.items():
            var = self._vars.get(name)
            if var is None:
                raise FmuError(f"the plant FMU has no variable {name!r}")
            vr = [var.valueReference]
            if var.type in ("Integer", "Int32"):
                (self._fmu.setInteger if self.fmi_version == 2 else self._fmu.setInt32)(
                    vr, [int(value)])
            elif var.type == "Boolean":
                self._fmu.setBoolean(vr, [bool(value)])
            else:
                (self._fmu.setReal if self.fmi_version == 2 else self._fmu.setFloat64)(
                    vr, [float(value)])

    def outputs(self) -> tuple[float, float, float, float]:
        """(x [m], phi [rad], x_dot [m/s], phi_dot [rad/s]) at the current time."""
        if self._get_real(*self._get_args) > WARNING:
            raise FmuError(f"{_CALLS[self.fmi_version][1]} failed at t = {self.time_s:.6f} s")
        o = self._out
        at = self._x_at
        if at is None:
            return o[0], o[1], o[2], o[3]
        x, phi = o[at[0]], o[at[1]]
        x_dot, phi_dot = self._derived(x, phi)
        return (x, phi, x_dot if at[2] is None else o[at[2]],
                phi_dot if at[3] is None else o[at[3]])

    def _derived(self, x: float, phi: float) -> tuple[float, float]:
        """The velocities as the backward differences of the positions over the last step,
        [m/s] and [rad/s] (0 before the first step), for the ones the FMU does not give."""
        t, cur = self.time_s, self._cur
        if cur is None or cur[0] != t:
            prev = cur
            if prev is None or t <= prev[0]:
                velocity = (0.0, 0.0)
            else:
                h = t - prev[0]
                velocity = ((x - prev[1]) / h, (phi - prev[2]) / h)
            self._cur = cur = (t, x, phi, velocity)
        return cur[3]

    def step(self, h_s: float, force_n: float, eta_x_n: float, eta_phi_n_m: float,
             payload_mass_kg: float) -> None:
        """Holds the inputs for h_s seconds and advances the FMU by them."""
        i = self._in
        pick = self._pick
        if pick is None:
            i[0], i[1], i[2], i[3] = force_n, eta_x_n, eta_phi_n_m, payload_mass_kg
        else:
            values = (force_n, eta_x_n, eta_phi_n_m, payload_mass_kg)
            for j, k in enumerate(pick):
                i[j] = values[k]
        if self._set_real(*self._set_args) > WARNING:
            raise FmuError(f"{_CALLS[self.fmi_version][0]} rejected inputs force={force_n}, "
                           f"eta_x={eta_x_n}, eta_phi={eta_phi_n_m}, "
                           f"payload_mass={payload_mass_kg} at t = {self.time_s:.6f} s")
        if self._do_step(self._component, self.time_s, h_s, *self._step_tail) > WARNING:
            raise FmuError(f"{_CALLS[self.fmi_version][2]} failed from t = {self.time_s:.6f} s "
                           f"(h = {h_s} s): the plant state is no longer finite or an input "
                           "is invalid")
        self.time_s += h_s

    def close(self) -> None:
        if self._instantiated:
            try:
                self._fmu.terminate()
            except Exception:  # noqa: BLE001 - a failed FMU may refuse to terminate
                pass
            self._fmu.freeInstance()
            self._instantiated = False
        shutil.rmtree(self._unzipdir, ignore_errors=True)

    def __enter__(self) -> CranePlant:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def check_plant(fmu: str | Path, variables: dict, start_values: dict,
                period_s: float) -> Resolved:
    """The roles of ``fmu`` as the bench's plant; ``ConfigError`` listing every problem."""
    fmu = Path(fmu)
    if not fmu.is_file():
        raise ConfigError("plant.fmu", [f"{fmu}: no such file"])
    try:
        md = read_model_description(str(fmu), validate=False)
    except Exception as exc:  # noqa: BLE001 - fmpy raises plain exceptions
        raise ConfigError("plant.fmu", [f"{fmu}: not a readable FMU ({exc})"]) from exc
    found, resolved = problems(fmu, md, variables, start_values, period_s)
    if found:
        raise ConfigError(f"plant FMU {fmu}", found)
    return resolved


def _trial_step(fmu: Path, start_values: dict, payload_mass_kg: float, period_s: float,
                roles: dict) -> None:
    """One step of a control period on a throwaway instance: a step size the FMU refuses is
    a configuration problem, told before anything runs."""
    try:
        with CranePlant(fmu, start_values, payload_mass_kg, roles=roles) as trial:
            trial.outputs()
            trial.step(period_s, 0.0, 0.0, 0.0, payload_mass_kg)
            trial.outputs()
    except FmuError as exc:
        raise ConfigError(f"plant FMU {fmu}", [
            f"refuses a step of the control period ({period_s:g} s): {exc}"]) from exc


def open_plant(scenario, crane_fmu: str | Path) -> CranePlant:
    """The scenario's plant at its start, its payload mass set: the FMU of
    ``scenario.plant.fmu``, checked (``check_plant``) and given one trial step, or else the
    project's crane ``crane_fmu`` (the FMI 2.0 one, as the caller built it; with
    ``plant.fmi_version: 3`` the FMI 3.0 one, built here) with the crane's parameters."""
    spec, payload = scenario.plant, scenario.payload(0.0)
    if not spec.fmu:
        if spec.fmi_version == 3:
            from hil.plant.build import fmu_path
            crane_fmu = fmu_path(fmi_version=3)
        return CranePlant(crane_fmu, spec.fmu_start_values(), payload)
    period = scenario.controller.period_s
    resolved = check_plant(spec.fmu, dict(spec.variables), dict(spec.start_values), period)
    if not getattr(read_model_description(spec.fmu).coSimulation,
                   "canBeInstantiatedOnlyOncePerProcess", False):
        _trial_step(Path(spec.fmu), dict(spec.start_values), payload, period, resolved.roles)
    return CranePlant(spec.fmu, dict(spec.start_values), payload, roles=resolved.roles)


def check_scenario_plant(scenario) -> None:
    """Before a run starts a process: ``check_plant`` of the scenario's own FMU, if it names
    one (a plant that does not fit ends the run with exit 2, nothing run), else the build
    of the crane FMU it asks for (not in the drive process, while the clock runs)."""
    spec = scenario.plant
    if spec.fmu:
        check_plant(spec.fmu, dict(spec.variables), dict(spec.start_values),
                    scenario.controller.period_s)
    else:
        from hil.plant.build import fmu_path
        fmu_path(fmi_version=spec.fmi_version)
