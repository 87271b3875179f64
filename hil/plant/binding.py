"""The loop's FMI calls through a ctypes binding of our own, for FMI 2.0 and 3.0.

fmpy's ``FMU2Slave.setReal``/``getReal``/``doStep`` (and ``FMU3Slave``'s) build new ctypes
arrays and wrap every call for logging, which costs more than the crane's RK4 step itself
(``crane-hil bench mil`` measures both). fmpy instantiates, initialises and frees the FMU
through its public API; the loop's three calls go through the FMU's binary loaded here a
second time with ``ctypes.CDLL``: the dynamic loader hands back the library fmpy loaded (the
same path), so the instance fmpy made is valid for these functions. Nothing of fmpy's
internals is read, so fmpy needs no pin for this.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

# FMI 2.0 (fmi2FunctionTypes.h) and FMI 3.0 (fmi3FunctionTypes.h): OK 0, warning 1.
WARNING = 1
PLATFORM = {2: "linux64", 3: "x86_64-linux"}  # binaries/<platform>/ of each standard


def binary_path(unzip_dir: str | Path, fmi_version: int, model_identifier: str) -> Path:
    """Where an FMU of ``fmi_version`` keeps its binary for this platform."""
    return Path(unzip_dir) / "binaries" / PLATFORM[fmi_version] / f"{model_identifier}.so"


@dataclass(frozen=True)
class LoopCalls:
    """The raw ctypes functions and the arguments that never change: the loop calls
    ``set_real(*set_args)``, ``get_real(*get_args)`` and ``do_step(instance, t, h,
    *step_tail)``, with no Python frame of ours in between (the arrays are filled in place)."""

    set_real: ctypes._CFuncPtr
    get_real: ctypes._CFuncPtr
    do_step: ctypes._CFuncPtr
    set_args: tuple
    get_args: tuple
    step_tail: tuple


def _fmi2(dll, instance, in_vr, inputs, out_vr, outputs) -> LoopCalls:
    real_io = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t,
               ctypes.POINTER(ctypes.c_double)]
    set_real, get_real, do_step = dll.fmi2SetReal, dll.fmi2GetReal, dll.fmi2DoStep
    for f in (set_real, get_real):
        f.argtypes, f.restype = real_io, ctypes.c_int
    do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    do_step.restype = ctypes.c_int
    return LoopCalls(set_real, get_real, do_step,
                     (instance, in_vr, len(in_vr), inputs),
                     (instance, out_vr, len(out_vr), outputs), (1,))


def _fmi3(dll, instance, in_vr, inputs, out_vr, outputs) -> LoopCalls:
    # fmi3SetFloat64(instance, vr*, nvr, values*, nValues): one value per scalar variable
    real_io = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint32), ctypes.c_size_t,
               ctypes.POINTER(ctypes.c_double), ctypes.c_size_t]
    set_real, get_real, do_step = dll.fmi3SetFloat64, dll.fmi3GetFloat64, dll.fmi3DoStep
    for f in (set_real, get_real):
        f.argtypes, f.restype = real_io, ctypes.c_int
    flag = ctypes.POINTER(ctypes.c_bool)
    do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
                        flag, flag, flag, ctypes.POINTER(ctypes.c_double)]
    do_step.restype = ctypes.c_int
    # eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime: written by
    # the FMU, unread (the crane asks for no event mode and no early return)
    flags = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double())
    return LoopCalls(set_real, get_real, do_step,
                     (instance, in_vr, len(in_vr), inputs, len(inputs)),
                     (instance, out_vr, len(out_vr), outputs, len(outputs)),
                     (True, *(ctypes.byref(f) for f in flags)))


def loop_calls(library: Path, fmi_version: int, instance: int, in_vrs: list[int],
               out_vrs: list[int]) -> tuple[LoopCalls, ctypes.Array, ctypes.Array]:
    """The loop's calls of the FMU binary ``library`` for ``instance`` (fmpy's public
    ``component``), with the input and output value arrays they read and fill."""
    dll = ctypes.CDLL(str(library))
    vr = ctypes.c_uint if fmi_version == 2 else ctypes.c_uint32
    inputs = (ctypes.c_double * len(in_vrs))()
    outputs = (ctypes.c_double * len(out_vrs))()
    calls = (_fmi2 if fmi_version == 2 else _fmi3)(
        dll, instance, (vr * len(in_vrs))(*in_vrs), inputs, (vr * len(out_vrs))(*out_vrs),
        outputs)
    return calls, inputs, outputs
