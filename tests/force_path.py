"""The force path, traced: one lockstep run over the UDP bus with the controller and the drive
as threads of this process, every Python call of both profiled, and the calls that carry one
force command, from the law's output to the FMU's input, printed as JSON. Run inside a
private network namespace (``python tests/force_path.py CHANNEL PORT``, by
tests/test_force_path.py).

The command of cycle ``K`` is made one no other value of the run takes (``RAW`` per mille
plus a fraction, so that its forms differ: newtons, per mille, the RPDO's bytes, the raw
target, the force in effect). A call carries it when one of its arguments, or its return
value, is one of those forms (a bytes argument: containing the RPDO's data; a tuple or a list:
holding one). The forms come in the order the command takes them, and a call that carries a
form the command has already left behind (the supervisor's judgement of the command, the
drive's torque readback in its TPDO, the rows) reads it without passing it on: it is not on
the way to the FMU. The command is in one place at a time: once the drive has decoded it,
the controller holds only its echo (the torque actual 0x6077 it reads back is the force in
effect, by value). The path ends at the call of the plant's ``step`` with the force in
effect, the FMU's input. Each carrying call counts with its caller, which handed the force to
it or took it back.
"""

from __future__ import annotations

import json
import sys
import threading
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hil", "controller", "tests", "fmu")  # the repository's code
if str(ROOT) not in sys.path:  # run as a script
    sys.path.insert(0, str(ROOT))

import can  # noqa: E402

from controller import make_law  # noqa: E402
from hil.bus.transport import BusConfig, open_bus  # noqa: E402
from hil.canopen.cia402 import ENABLE_OPERATION  # noqa: E402
from hil.canopen.network import load_network  # noqa: E402
from hil.config.scenario import load_scenario  # noqa: E402
from hil.control.node import ControllerNode  # noqa: E402
from hil.drive.node import DriveNode  # noqa: E402
from hil.plant.build import fmu_path  # noqa: E402

K = 5          # the cycle whose command is traced
RAW = -777     # its target torque [per mille], a value no counter or position of the run takes
FRACTION = 0.3  # of a per mille: the law's newtons differ from the force put into effect
N_U, N_BYTES, N_RAW, N_APPLIED = range(4)  # the forms, in the order the command takes them


class Tracer:
    """A profile function (``sys.setprofile``) for both threads: ``arm(...)`` at the law's
    output, then each call that carries a form of the command not behind the current one is
    a hit, until the plant's ``step`` (``sink``) gets the force in effect."""

    def __init__(self, sink):
        self.sink = sink
        self.armed = self.done = False
        self.stage = N_U
        self.owner: int | None = None  # the thread that decoded the command (the drive's)
        self.hits: list[tuple[str, str, str, str]] = []  # (file, function, caller's file, ...)

    def arm(self, u_n: float, applied_n: float, rpdo: bytes, caller) -> None:
        self.u_n, self.applied_n, self.rpdo = u_n, applied_n, rpdo
        self.hits.append((*_where(caller), "", ""))  # it takes the law's output
        self.armed = True

    def _form(self, value, depth: int = 0) -> int | None:
        if type(value) is float:
            return N_U if value == self.u_n else N_APPLIED if value == self.applied_n else None
        if type(value) is int:
            return N_RAW if value == RAW else None
        if isinstance(value, (bytes, bytearray, memoryview)):
            return N_BYTES if bytes(value).find(self.rpdo) >= 0 else None
        if isinstance(value, can.Message):  # (none while it is made)
            data = getattr(value, "data", None)
            return None if data is None else self._form(bytes(data), depth)
        if isinstance(value, (tuple, list)) and depth == 0:
            forms = [f for f in (self._form(v, 1) for v in value) if f is not None]
            return max(forms) if forms else None
        return None

    def __call__(self, frame, event, arg):
        if not self.armed or self.done or event not in ("call", "return"):
            return
        code = frame.f_code
        if event == "call":
            names = code.co_varnames[:code.co_argcount + code.co_kwonlyargcount
                                     + bool(code.co_flags & 0x04)]
            local = frame.f_locals
            values = [local.get(n) for n in names]
        else:
            values = [arg]
        forms = [f for f in (self._form(v) for v in values) if f is not None]
        if not forms or max(forms) < self.stage:
            return
        if self.owner is not None and threading.get_ident() != self.owner:
            return
        self.stage = max(forms)
        if self.stage >= N_RAW:
            self.owner = threading.get_ident()
        self.hits.append((*_where(frame), *_where(frame.f_back)))
        if event == "call" and code is self.sink and self.stage == N_APPLIED:
            self.done = True


def _where(frame) -> tuple[str, str]:
    """(file relative to the repository, function) of ``frame``; generated code names the
    module that generated it (the codec's encoders and decoders: ``<hil.bus.codec NAME>``)."""
    if frame is None:
        return "", ""
    name = frame.f_code.co_filename
    if name.startswith("<hil."):
        name = str(ROOT / (name[1:].split()[0].replace(".", "/") + ".py"))
    path = Path(name)
    try:
        name = path.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        name = f"external:{path.name}"
    if name.split("/")[0] not in PACKAGES:  # a venv inside the clone (make's .venv) is not ours
        name = f"external:{path.name}"
    return name, frame.f_code.co_qualname


class SpyLaw:
    """The scenario's law; at its ``K``-th step the command becomes the traced one."""

    def __init__(self, law, node_of, tracer: Tracer):
        self._law, self._node_of, self._tracer, self.steps = law, node_of, tracer, 0

    def step(self, *args):
        u = self._law.step(*args)
        self.steps += 1
        if self.steps != K:
            return u
        node = self._node_of()
        res = node.link.n_per_pm
        u = (RAW + FRACTION) * res
        applied = RAW * res  # what the drive computes from the target it receives
        assert applied % 0.25, "the traced force must differ from the 0.25 N readback"
        self._tracer.arm(u, applied, node.link.rpdo_data(ENABLE_OPERATION, u),
                         sys._getframe(1))
        return u

    def __getattr__(self, name):
        return getattr(self._law, name)


def main(channel: str, port: int) -> dict:
    sc = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    sc = replace(sc, run=replace(sc.run, duration_s=0.02, settle_time_s=0.0))
    network = load_network(sc.network)
    cfg = BusConfig(interface="udp_multicast", channel=channel, port=port, private_netns=True)
    with open_bus(cfg) as b_drive, open_bus(cfg) as b_ctrl:
        drive = DriveNode(sc, fmu_path(), network, b_drive, "lockstep")
        tracer = Tracer(type(drive.crane.plant).step.__code__)
        nodes = {}
        law = SpyLaw(make_law(sc.controller), lambda: nodes["controller"], tracer)
        nodes["controller"] = ControllerNode(sc, network, b_ctrl, "lockstep", law=law)
        threading.setprofile(tracer)
        thread = threading.Thread(target=drive.run, daemon=True)
        thread.start()
        sys.setprofile(tracer)
        try:
            report = nodes["controller"].run()
        finally:
            sys.setprofile(None)
            threading.setprofile(None)
        thread.join(10)
    return {"outcome": report.outcome, "reached_fmu": tracer.done,
            "hits": [list(h) for h in tracer.hits]}


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1], int(sys.argv[2]))))
