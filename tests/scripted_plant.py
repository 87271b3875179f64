"""A scripted CANopen plant for unit tests of the master side (``hil.canopen.master``,
``hil.control``): no process, no network namespace, no FMU, no thread of its own.

``ScriptedPlant`` answers each frame the master sends at once, from CiA 301/402 written out
here by hand (not through the bench's own ``hil.canopen.slave`` or ``hil.drive``): boot-ups
on NMT reset communication (and reset node), NMT start, stop and pre-operational, heartbeats
of the nodes operational or stopped (and of any node reset after the start-up), expedited SDO
from a store of object values (the shipped EDS's defaults), a CiA 402 state machine driven by
the RPDO's controlword, and on each SYNC the TPDOs as the mappings the master wrote into the
store say; the torque actual value 0x6077 is the last target, clipped to 0x6072, in
OPERATION ENABLED with mode 0x6061 = 10, else 0. A test scripts what goes wrong:
a TPDO ``dropped``, ``held`` (sent after the next SYNC, stamped before it) or ``late`` (it
comes a given time after its SYNC, and the fake clock runs to it), an SDO ``aborts``. ``ScriptedBus`` is the python-can bus both the master's canopen notifier thread and
the controller's loop read: on an empty inbox, the loop's own thread lets the ``FakeClock``
run for the timeout (so a test never waits in wall time), any other thread waits briefly.
"""

from __future__ import annotations

import struct
import threading
from collections import deque
from pathlib import Path

import can
import canopen

ROOT = Path(__file__).resolve().parents[1] / "configs" / "canopen"
# CiA 402 statuswords (the bits Table 30 reads) and the controlword's transitions (Table 27)
STATUSWORD = {"SOD": 0x0250, "RTSO": 0x0231, "SO": 0x0233, "OE": 0x0237, "QS": 0x0217}
SHUTDOWN, SWITCH_ON, ENABLE, QUICK_STOP, DISABLE = 0x06, 0x07, 0x0F, 0x02, 0x00
NEXT_STATE = {("SOD", SHUTDOWN): "RTSO", ("RTSO", SWITCH_ON): "SO", ("SO", ENABLE): "OE",
              ("RTSO", ENABLE): "SO", ("OE", QUICK_STOP): "QS", ("SO", QUICK_STOP): "SOD",
              ("RTSO", QUICK_STOP): "SOD", ("SO", SHUTDOWN): "RTSO", ("OE", SHUTDOWN): "RTSO"}
SIGNED = {0x02, 0x03, 0x04}  # CiA 301 INTEGER8/16/32
HEARTBEAT = {"operational": 0x05, "stopped": 0x04, "pre-operational": 0x7F}
ABORT_NO_OBJECT = 0x06020000


class ScriptedBus(can.BusABC):
    def __init__(self, plant: ScriptedPlant, clock):
        super().__init__(channel="scripted")
        self.plant, self.clock = plant, clock
        self.inbox: deque[can.Message] = deque()
        self.sent: list[can.Message] = []
        self._cond = threading.Condition()
        self._loop = threading.current_thread()
        plant.bus = self

    def send(self, msg: can.Message, timeout=None) -> None:
        self.sent.append(msg)
        self.put([*self.plant.due(), *self.plant.answer(msg)])

    def put(self, frames) -> None:
        with self._cond:
            self.inbox.extend(frames)
            self._cond.notify_all()

    def recv(self, timeout=None):
        with self._cond:
            self.inbox.extend(self.plant.due())
            if not self.inbox:
                if threading.current_thread() is not self._loop:  # canopen's notifier
                    self._cond.wait(0.005)
                elif timeout and self.plant.comes_within(timeout):
                    self.clock.sleep_until(self.plant.later[0][0])
                    self.inbox.extend(self.plant.due())
                elif timeout:
                    self.clock.advance(timeout)
                    self.inbox.extend(self.plant.heartbeats())  # (the time that passed)
            return self.inbox.popleft() if self.inbox else None

    def frames(self, cob_id: int) -> list[bytes]:
        return [bytes(m.data) for m in self.sent if m.arbitration_id == cob_id]

    def shutdown(self) -> None:
        super().shutdown()


def _frame(cob_id: int, data: bytes, timestamp: float = 0.0) -> can.Message:
    return can.Message(arbitration_id=cob_id, data=data, is_extended_id=False,
                       timestamp=timestamp)


class ScriptedNode:
    """One node's object values, from its EDS's defaults, as SDO writes change them."""

    def __init__(self, node_id: int, eds: str):
        self.node_id = node_id
        self.od = canopen.import_od(str(ROOT / eds), node_id)
        self.values: dict[tuple[int, int], int] = {}
        for obj in self.od.values():
            for var in (obj.values() if hasattr(obj, "subindices") else [obj]):
                if isinstance(var.default, int):
                    self.values[(var.index, var.subindex)] = var.default
        self.nmt = "pre-operational"
        self.beats = False  # heartbeats also while pre-operational (reset during a run)

    def var(self, index: int, sub: int):
        obj = self.od[index]
        return obj[sub] if hasattr(obj, "subindices") else obj

    def pdo(self, mapping: int, values: dict[int, int]) -> bytes:
        """A PDO's data as mapping object ``mapping`` (0x1600.., 0x1A00..) holds it now."""
        out = b""
        for s in range(1, self.values[(mapping, 0)] + 1):
            e = self.values[(mapping, s)]
            index, bits = e >> 16, e & 0xFF
            signed = self.var(index, (e >> 8) & 0xFF).data_type in SIGNED
            out += values[index].to_bytes(bits // 8, "little", signed=signed)
        return out

    def unpack(self, mapping: int, data: bytes) -> dict[int, int]:
        out, at = {}, 0
        for s in range(1, self.values[(mapping, 0)] + 1):
            e = self.values[(mapping, s)]
            index, n = e >> 16, (e & 0xFF) // 8
            signed = self.var(index, (e >> 8) & 0xFF).data_type in SIGNED
            out[index] = int.from_bytes(data[at:at + n], "little", signed=signed)
            at += n
        return out


class ScriptedPlant:
    """The drive (node 1, CiA 402) and the encoder (node 2, CiA 406) of configs/canopen."""

    def __init__(self, clock, heartbeat_s: float = 0.1):
        self.clock = clock
        self.bus: ScriptedBus | None = None
        self.drive = ScriptedNode(1, "crane_drive.eds")
        self.encoder = ScriptedNode(2, "crane_encoder.eds")
        self.nodes = {1: self.drive, 2: self.encoder}
        self.state = "SOD"
        self.controlword = DISABLE
        self.target_permille = 0
        self.syncs = 0          # SYNCs received
        self.position = lambda n: 10 * n      # increments at the n-th SYNC (from 1)
        self.angle = lambda n: 3 * n          # measuring units
        self.dropped: set[tuple[int, str]] = set()   # (SYNC number, "drive" | "encoder")
        self.held: set[tuple[int, str]] = set()      # ... sent after the next SYNC instead
        self.late: dict[tuple[int, str], float] = {}  # ... comes this long after its SYNC
        self.later: list[tuple[float, can.Message]] = []  # (when, frame) of the late ones
        self.aborts: dict[tuple[int, int, int], int] = {}  # (node, index, sub) -> code
        self.sdo_log: list[tuple[int, str, int, int, int | None]] = []  # node, r/w, idx, sub, v
        self.nmt_log: list[tuple[int, int]] = []   # (command, node id)
        self.rpdos: list[tuple[int, int]] = []     # (controlword, target per mille) received
        self._late: list[can.Message] = []
        self._heartbeat_s, self._last_beat = heartbeat_s, clock.now()

    # -- the frames ------------------------------------------------------------------------
    def answer(self, msg: can.Message) -> list[can.Message]:
        cob, data = msg.arbitration_id, bytes(msg.data)
        if cob == 0x000:
            return self._nmt(data[0], data[1])
        if cob == 0x080:
            return self._sync()
        if 0x601 <= cob <= 0x67F and cob - 0x600 in self.nodes:
            return self._sdo(self.nodes[cob - 0x600], data)
        if cob == self.drive.values[(0x1400, 1)] & 0x7FF:
            v = self.drive.unpack(0x1600, data)
            self.controlword, self.target_permille = v[0x6040], v.get(0x6071, 0)
            self.rpdos.append((self.controlword, self.target_permille))
        return []

    def _nmt(self, command: int, node_id: int) -> list[can.Message]:
        self.nmt_log.append((command, node_id))
        out = []
        for nid, node in self.nodes.items():
            if node_id not in (0, nid):
                continue
            if command in (0x81, 0x82):  # reset node / communication: a boot-up, pre-op
                node.nmt = "pre-operational"
                node.beats = node.beats or self.state == "OE"  # (a reset mid-run)
                out.append(_frame(0x700 + nid, b"\x00"))
                if command == 0x81:
                    self.state = "SOD"
            elif command == 0x02:
                node.nmt = "stopped"
            elif command == 0x01:
                node.nmt = "operational"
            elif command == 0x80:
                node.nmt = "pre-operational"
        return out

    def _sdo(self, node: ScriptedNode, data: bytes) -> list[can.Message]:
        command, index, sub = data[0], *struct.unpack_from("<HB", data, 1)
        reply = 0x580 + node.node_id
        code = self.aborts.get((node.node_id, index, sub))
        if code is None and (index, sub) not in node.values:
            code = ABORT_NO_OBJECT
        if code is not None:
            return [_frame(reply, struct.pack("<BHBI", 0x80, index, sub, code))]
        if command & 0xE0 == 0x20:  # expedited download
            n = 4 - ((command >> 2) & 3) if command & 1 else 4
            value = int.from_bytes(data[4:4 + n], "little")
            node.values[(index, sub)] = value
            if (node.node_id, index) == (1, 0x6060):
                node.values[(0x6061, 0)] = value  # the mode in effect follows the request
            self.sdo_log.append((node.node_id, "w", index, sub, value))
            return [_frame(reply, struct.pack("<BHB4x", 0x60, index, sub))]
        n = max(1, len(node.var(index, sub)) // 8)
        self.sdo_log.append((node.node_id, "r", index, sub, None))
        value = node.values[(index, sub)] & ((1 << (8 * n)) - 1)
        return [_frame(reply, struct.pack("<BHB", 0x43 | ((4 - n) << 2), index, sub)
                       + value.to_bytes(n, "little") + bytes(4 - n))]

    def _sync(self) -> list[can.Message]:
        """The RPDO received acts at this SYNC (transmission type 1), then the TPDOs."""
        self.syncs += 1
        n = self.syncs
        self.state = NEXT_STATE.get((self.state, self.controlword & 0x8F),
                                    "SOD" if self.controlword == DISABLE else self.state)
        out, self._late = self._late, []
        for name, node, mapping, values in (
                ("drive", self.drive, 0x1A00, {0x6041: STATUSWORD[self.state],
                                               0x6064: self.position(n),
                                               0x6061: self.drive.values[(0x6061, 0)],
                                               0x6077: self.applied_permille()}),
                ("encoder", self.encoder, 0x1A00, {0x6004: self.angle(n)})):
            if node.nmt != "operational" or (n, name) in self.dropped:
                continue
            cob = node.values[(0x1800, 1)]
            if cob & 0x80000000:
                continue
            if (n, name) in self.held:  # comes after the next SYNC, stamped before it
                self._late.append(_frame(cob & 0x7FF, node.pdo(mapping, values), 1.0))
            elif (n, name) in self.late:
                self.later.append((self.clock.now() + self.late[(n, name)],
                                   _frame(cob & 0x7FF, node.pdo(mapping, values))))
                self.later.sort(key=lambda e: e[0])
            else:
                out.append(_frame(cob & 0x7FF, node.pdo(mapping, values)))
        return out + self.heartbeats()

    def comes_within(self, timeout: float) -> bool:
        """A late frame comes within ``timeout`` from now."""
        return bool(self.later) and self.later[0][0] <= self.clock.now() + timeout

    def due(self) -> list[can.Message]:
        """The late frames whose time has come, taken."""
        now, out = self.clock.now(), []
        while self.later and self.later[0][0] <= now:
            out.append(self.later.pop(0)[1])
        return out

    def heartbeats(self) -> list[can.Message]:
        """The heartbeats due by now (one per node per period, however long it was)."""
        if self.clock.now() - self._last_beat < self._heartbeat_s:
            return []
        self._last_beat = self.clock.now()
        return [_frame(0x700 + nid, bytes((HEARTBEAT[node.nmt],)))
                for nid, node in self.nodes.items() if node.nmt != "pre-operational"
                or node.beats]

    def applied_permille(self) -> int:
        """0x6077: the target clipped to 0x6072, only in OPERATION ENABLED in mode 10."""
        if self.state != "OE" or self.drive.values[(0x6061, 0)] != 10:
            return 0
        limit = self.drive.values[(0x6072, 0)]
        return max(-limit, min(limit, self.target_permille))
