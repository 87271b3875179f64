"""The crane FMU, stepped by fmpy's ``FMU2Slave``, with a fast path for the 1 kHz loop.

fmpy's ``setReal``/``getReal`` build new ctypes arrays and log-wrap every call, which costs
more than the RK4 step itself. ``CranePlant`` instantiates and initialises the FMU through
fmpy's normal API, then calls the raw ``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` with
arrays allocated once. fmpy keeps the loaded functions in ``FMU2Slave._functions``, an
internal: ``_raw_functions`` is the one place that reads it, and fails with the fmpy version
if it moves (fmpy is pinned for this). Any status other than OK/warning raises ``FmuError``.
"""

from __future__ import annotations

import ctypes
import shutil
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from hil.errors import FmuError, internal

INPUTS = ("force", "eta_x", "eta_phi", "payload_mass")
OUTPUTS = ("x", "phi", "x_dot", "phi_dot")
_FMI2_WARNING = 1


def _raw_functions(fmu: FMU2Slave, *names: str) -> tuple:
    """The ctypes functions fmpy loaded from the FMU's binary (fmpy internal, see above)."""
    import fmpy

    functions = getattr(fmu, "_functions", None)
    if not isinstance(functions, dict) or not all(n in functions for n in names):
        raise internal("fmpy", fmpy.__version__,
                       f"FMU2Slave._functions holding {', '.join(names)}")
    return tuple(functions[n] for n in names)


class CranePlant:
    """One instance of the crane FMU; ``step`` advances it with the inputs held constant."""

    def __init__(self, fmu_path: str | Path, start_values: dict[str, float | int],
                 payload_mass_kg: float, start_time_s: float = 0.0):
        self.fmu_path = Path(fmu_path)
        md = read_model_description(str(self.fmu_path))
        self._vr = {v.name: v.valueReference for v in md.modelVariables}
        self._types = {v.name: v.type for v in md.modelVariables}
        self._unzipdir = extract(str(self.fmu_path))
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzipdir,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName="crane")
        self._instantiated = False
        try:
            self._fmu.instantiate()
            self._instantiated = True
            self._fmu.setupExperiment(startTime=start_time_s)
            self._fmu.enterInitializationMode()
            self.set_values({**start_values, "payload_mass": payload_mass_kg})
            self._fmu.exitInitializationMode()
        except Exception as exc:
            self.close()
            raise FmuError(f"cannot initialise the crane FMU {self.fmu_path}: {exc}") from exc

        try:
            self._set_real, self._get_real, self._do_step = _raw_functions(
                self._fmu, "fmi2SetReal", "fmi2GetReal", "fmi2DoStep")
        except Exception:
            self.close()
            raise
        self._component = self._fmu.component
        self._in_vr = (ctypes.c_uint * 4)(*(self._vr[n] for n in INPUTS))
        self._out_vr = (ctypes.c_uint * 4)(*(self._vr[n] for n in OUTPUTS))
        self._in = (ctypes.c_double * 4)()
        self._out = (ctypes.c_double * 4)()
        self.time_s = start_time_s

    def set_values(self, values: dict[str, float | int]) -> None:
        """Sets variables by name through fmpy's normal API (set-up, not the hot path)."""
        for name, value in values.items():
            if name not in self._vr:
                raise FmuError(f"the crane FMU has no variable {name!r}")
            if self._types[name] == "Integer":
                self._fmu.setInteger([self._vr[name]], [int(value)])
            else:
                self._fmu.setReal([self._vr[name]], [float(value)])

    def outputs(self) -> tuple[float, float, float, float]:
        """(x [m], phi [rad], x_dot [m/s], phi_dot [rad/s]) at the current time."""
        if self._get_real(self._component, self._out_vr, 4, self._out) > _FMI2_WARNING:
            raise FmuError(f"fmi2GetReal failed at t = {self.time_s:.6f} s")
        o = self._out
        return o[0], o[1], o[2], o[3]

    def step(self, h_s: float, force_n: float, eta_x_n: float, eta_phi_n_m: float,
             payload_mass_kg: float) -> None:
        """Holds the inputs for h_s seconds and advances the FMU by them."""
        i = self._in
        i[0], i[1], i[2], i[3] = force_n, eta_x_n, eta_phi_n_m, payload_mass_kg
        if self._set_real(self._component, self._in_vr, 4, i) > _FMI2_WARNING:
            raise FmuError(f"fmi2SetReal rejected inputs force={force_n}, eta_x={eta_x_n}, "
                           f"eta_phi={eta_phi_n_m}, payload_mass={payload_mass_kg} "
                           f"at t = {self.time_s:.6f} s")
        if self._do_step(self._component, self.time_s, h_s, 1) > _FMI2_WARNING:
            raise FmuError(f"fmi2DoStep failed from t = {self.time_s:.6f} s (h = {h_s} s): "
                           "the plant state is no longer finite or an input is invalid")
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
