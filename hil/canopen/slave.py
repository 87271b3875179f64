"""A CiA 301 slave on canopen's ``LocalNode``, driven by its node's loop (no threads).

``LocalNode`` gives the object dictionary from the EDS and an SDO server with read and write
hooks. What a standard device does beyond that is here, because LocalNode does not do it
(it sends no boot-up, reports state 0 in its heartbeat, answers SDO when STOPPED, and neither
applies RPDOs nor sends TPDOs):

- NMT: boot-up message (0x700 + id, ``00``) at power-on and after a reset, then
  PRE-OPERATIONAL; start, stop, pre-operational, reset node, reset communication;
- heartbeat producer (0x1017, ms) with the NMT state; heartbeat consumer (0x1016, sub n:
  node id << 16 | time in ms, 0 = not used, the default): armed by the first heartbeat of
  that node, it calls ``on_heartbeat_lost`` once when the next one is overdue;
- SDO server gated by the NMT state (none in STOPPED), with CiA 301 abort codes: unknown
  object 0x06020000, unknown sub-index 0x06090011, read-only 0x06010002, wrong length
  0x06070010 (LocalNode), value range 0x06090030/31/32 and PDO rules (here and in devices),
  present device state 0x08000022 (a device's ``write_object``: the servo refuses, while
  enabled, a change of what its master set);
- PDO configuration rules: a mapping is changed only while its PDO is invalid (COB-ID bit
  31) and its count is 0, entries must exist, be mappable and fit 64 bits;
- the PDOs as the object dictionary holds them, compiled into codecs (``pdo.py``) when the
  slave enters OPERATIONAL; PDOs exist only in OPERATIONAL;
- EMCY (0x080 + id, ``<HB5s>``).

A device (the servo drive, the encoder) subclasses it: ``read_object`` answers live objects,
``write_object`` checks and acts on writes, ``on_reset``, ``on_nmt_change`` and
``on_heartbeat_lost`` react.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

import canopen
from canopen.sdo import SdoAbortedError

from hil.canopen.cia301 import (ABORT_DEVICE_STATE, ABORT_NOT_EXIST, ABORT_NOT_MAPPABLE,
                                 ABORT_PDO_LENGTH, ABORT_SUB_NOT_EXIST, ABORT_UNSUPPORTED_ACCESS,
                                 ABORT_VALUE_HIGH, ABORT_VALUE_LOW, ABORT_VALUE_RANGE, INITIALISING,
                                 NMT_PRE_OPERATIONAL, NMT_RESET_COMMUNICATION, NMT_RESET_NODE,
                                 NMT_START, NMT_STATES, NMT_STOP, OPERATIONAL, PDO_INVALID,
                                 PRE_OPERATIONAL, STOPPED)
from hil.canopen.pdo import Pdo, compile_pdo, mapped_variables, split_entry
from hil.canopen.sdo_gate import SdoGate
from hil.errors import ConfigError, internal

_EMCY = struct.Struct("<HB5s")


def _without_nmt_slave(node: canopen.LocalNode) -> None:
    """LocalNode starts a heartbeat thread of its own when 0x1017 is written (reporting state
    0); this slave produces its heartbeat itself. The hook is a canopen internal: this is
    the one place that touches it, and it fails with canopen's version if it moves."""
    callbacks = getattr(node, "_write_callbacks", None)
    if not isinstance(callbacks, list) or node.nmt.on_write not in callbacks:
        raise internal("canopen", canopen.__version__,
                       "LocalNode._write_callbacks holding NmtSlave.on_write")
    callbacks.remove(node.nmt.on_write)


class Slave:
    """One CANopen device. ``send(cob_id, data)`` puts a frame on the bus; ``event(kind,
    text)`` records what happened; the node's loop calls ``on_nmt``, ``on_sdo`` and
    ``poll``."""

    def __init__(self, name: str, node_id: int, od, bus, send: Callable[[int, bytes], None],
                 event: Callable[[str, str], None]):
        self.name = name
        self.node_id = node_id
        self._send = send
        self._event = event
        self.network = canopen.Network(bus)  # only for the SDO server's replies
        self.local = canopen.LocalNode(node_id, od)
        _without_nmt_slave(self.local)
        self.local.associate_network(self.network)
        self.local.add_read_callback(self._on_read)
        self.local.add_write_callback(self._on_write)
        self.od = self.local.object_dictionary
        self.nmt_state = INITIALISING
        self.sdo_cob_id = 0x600 + node_id
        self._sdo_gate = SdoGate(name, self.local.sdo, lambda data: send(0x580 + node_id, data))
        self.tpdos: list[Pdo] = []
        self.rpdos: dict[int, Pdo] = {}  # by COB-ID
        self._heartbeat_due: float | None = None
        self._consumed: dict[int, float] = {}  # node id -> when its heartbeat is due (armed)
        self._values: dict[tuple[int, int], object] = {}  # decoded by value()
        self.sdo_requests = 0
        self.emcy_sent = 0

    # -- objects ----------------------------------------------------------------------
    def variable(self, index: int, sub: int = 0):
        """The object dictionary entry of (index, sub); SDO aborts as CiA 301 says."""
        if index not in self.od:
            raise SdoAbortedError(ABORT_NOT_EXIST)
        obj = self.od[index]
        if isinstance(obj, canopen.objectdictionary.ODVariable):
            return obj
        if sub not in obj:
            raise SdoAbortedError(ABORT_SUB_NOT_EXIST)
        return obj[sub]

    def value(self, index: int, sub: int = 0):
        """What the object holds now (stored, else its EDS default).

        Kept once decoded (the drive reads some objects at every SYNC and every heartbeat
        poll: each read is a dictionary walk and a decode, a few us); the kept values are
        dropped whenever the store can change: a write of the device's own (``store``), an
        SDO request (``on_sdo``), a reset (``boot``)."""
        try:
            return self._values[index, sub]
        except KeyError:
            pass
        var = self.variable(index, sub)
        try:
            value = var.decode_raw(self.local.data_store[index][sub])
        except KeyError:
            value = var.value if var.value is not None else var.default
        self._values[index, sub] = value
        return value

    def store(self, index: int, sub: int, value) -> None:
        """Stores a value without the write checks (the device's own writes)."""
        var = self.variable(index, sub)
        self.local.data_store.setdefault(index, {})[sub] = var.encode_raw(value)
        self._values.clear()

    def read_object(self, index: int, sub: int):
        """A live value for an SDO read (None: the stored one)."""
        return None

    def write_object(self, index: int, sub: int, value) -> None:
        """Checks (raise ``SdoAbortedError``) and acts on a write, before it is stored."""

    def on_reset(self, application: bool) -> None:
        """After NMT reset node (``application``) or reset communication, before boot-up."""

    def on_nmt_change(self, old: int, new: int) -> None:
        """After the NMT state changed (not for resets)."""

    def on_heartbeat_lost(self, node_id: int, time_ms: int) -> None:
        """A heartbeat this device consumes (0x1016) is overdue."""

    def _on_read(self, index, subindex, od):
        return self.read_object(index, subindex)

    def _on_write(self, index, subindex, od, data):
        value = od.decode_raw(bytes(data)) if od.fixed_size else bytes(data)
        if 0x1400 <= index <= 0x15FF or 0x1800 <= index <= 0x19FF:
            self._check_pdo_communication(index, subindex, value)
        elif 0x1600 <= index <= 0x17FF or 0x1A00 <= index <= 0x1BFF:
            self._check_pdo_mapping(index, subindex, value)
        elif index == 0x1017:
            self._heartbeat_due = None  # restarted from the new period at the next poll
        self.write_object(index, subindex, value)

    # -- NMT and heartbeat -------------------------------------------------------------
    def boot(self, application: bool = True, now: float | None = None) -> None:
        """Power-on or reset: restore the defaults, send the boot-up, enter PRE-OPERATIONAL."""
        self.nmt_state = INITIALISING
        if application:
            self.local.data_store.clear()
        else:
            for index in [i for i in self.local.data_store if 0x1000 <= i <= 0x1FFF]:
                del self.local.data_store[index]
        self._values.clear()
        self.on_reset(application)
        self.tpdos, self.rpdos = [], {}
        self._consumed = {}  # disarmed: the next heartbeat arms it again
        self._send(0x700 + self.node_id, b"\x00")
        self.nmt_state = PRE_OPERATIONAL
        self._heartbeat_due = None
        self._event("nmt", f"{self.name}: boot-up, PRE-OPERATIONAL")

    def on_nmt(self, data: bytes) -> bool:
        """An NMT command ``[command, node-id or 0]``; False if it was not for this node."""
        if len(data) != 2 or data[1] not in (0, self.node_id):
            return False
        command = data[0]
        if command in (NMT_RESET_NODE, NMT_RESET_COMMUNICATION):
            self.boot(application=command == NMT_RESET_NODE)
            return True
        new = {NMT_START: OPERATIONAL, NMT_STOP: STOPPED,
               NMT_PRE_OPERATIONAL: PRE_OPERATIONAL}.get(command)
        if new is None:
            self._event("nmt", f"{self.name}: unknown NMT command 0x{command:02X} ignored")
            return False
        old, self.nmt_state = self.nmt_state, new
        if new == OPERATIONAL and old != OPERATIONAL:
            self.compile_pdos()
        if new != OPERATIONAL:
            self.tpdos, self.rpdos = [], {}
        if old != new:
            self._event("nmt", f"{self.name}: {NMT_STATES[old]} -> {NMT_STATES[new]}")
            self.on_nmt_change(old, new)
        return True

    def consumed_heartbeats(self) -> dict[int, int]:
        """0x1016 as it is now: node id -> consumer time [ms], the entries in use."""
        if 0x1016 not in self.od:
            return {}
        entries = (self.value(0x1016, s) for s in range(1, self.value(0x1016, 0) + 1))
        return {e >> 16 & 0x7F: e & 0xFFFF for e in entries if e >> 16 & 0x7F and e & 0xFFFF}

    def on_heartbeat(self, node_id: int, now: float) -> None:
        """A heartbeat (or boot-up) of a node this device consumes: armed until then + time."""
        time_ms = self.consumed_heartbeats().get(node_id)
        if time_ms and self.nmt_state != INITIALISING:
            self._consumed[node_id] = now + time_ms / 1000.0

    def _consume(self, now: float) -> float:
        """The heartbeats overdue now (each once, until the node is heard again); returns
        when the next one is due (inf if none is armed)."""
        for node_id, due in list(self._consumed.items()):
            if now >= due:
                del self._consumed[node_id]
                time_ms = self.consumed_heartbeats().get(node_id, 0)
                self._event("heartbeat_lost", f"{self.name}: no heartbeat of node {node_id} "
                                              f"for {time_ms} ms (0x1016)")
                self.on_heartbeat_lost(node_id, time_ms)
        return min(self._consumed.values(), default=float("inf"))

    def poll(self, now: float) -> float:
        """Sends the heartbeat when due and checks those consumed; returns when the next
        thing is due (inf if nothing)."""
        consumed = self._consume(now) if self._consumed else float("inf")
        return min(consumed, self._produce(now))

    def _produce(self, now: float) -> float:
        """Sends the heartbeat when due; returns when it is next due (inf if off)."""
        period_ms = self.value(0x1017) if self.nmt_state != INITIALISING else 0
        if not period_ms:
            self._heartbeat_due = None
            return float("inf")
        if self._heartbeat_due is None:
            self._heartbeat_due = now
        if now >= self._heartbeat_due:
            self._send(0x700 + self.node_id, bytes((self.nmt_state,)))
            self._heartbeat_due += period_ms / 1000.0
            if self._heartbeat_due < now:  # a stall: no burst of heartbeats
                self._heartbeat_due = now + period_ms / 1000.0
        return self._heartbeat_due

    # -- SDO and EMCY ------------------------------------------------------------------
    def on_sdo(self, data: bytes, timestamp: float) -> None:
        """An SDO request; one canopen's server cannot take raises ``FrameError`` (counted by
        the node), in every NMT state (``hil.canopen.sdo_gate``)."""
        gate = self._sdo_gate
        gate.check_length(data)  # no request at all: refused whatever the state
        if self.nmt_state in (STOPPED, INITIALISING):
            return  # a stopped device does not answer SDO
        self.sdo_requests += 1
        gate.check(data)
        try:
            self.local.sdo.on_request(self.sdo_cob_id, data, timestamp)
            gate.after(data)
        finally:
            self._values.clear()  # a download stored a value (after its write callbacks)

    def emcy(self, code: int, register: int, data: bytes = b"") -> None:
        """An EMCY (not in STOPPED); code 0 is 'error reset / no error'."""
        if self.nmt_state in (STOPPED, INITIALISING):
            return
        self.emcy_sent += 1
        self._send(0x80 + self.node_id, _EMCY.pack(code, register, data))

    # -- PDO configuration (CiA 301) ---------------------------------------------------
    @staticmethod
    def _pdo_objects(index: int) -> tuple[str, int, int]:
        """(kind R or T, communication index, mapping index) of a PDO object."""
        if index < 0x1800:
            base = 0x1400 + (index - 0x1400) % 0x200
            return "R", base, base + 0x200
        base = 0x1800 + (index - 0x1800) % 0x200
        return "T", base, base + 0x200

    def _check_pdo_communication(self, index: int, sub: int, value: int) -> None:
        kind, comm, mapping = self._pdo_objects(index)
        if sub == 1:
            was_valid = not self.value(comm, 1) & PDO_INVALID
            valid = not value & PDO_INVALID
            if was_valid and valid and value & 0x7FF != self.value(comm, 1) & 0x7FF:
                raise SdoAbortedError(ABORT_VALUE_RANGE)  # change the COB-ID while invalid
            if valid and not was_valid:
                self._check_mapping(kind, mapping, self.value(mapping, 0))
        elif sub == 2 and not (value <= 240 or value in (254, 255)
                               or (kind == "T" and value in (252, 253))):
            raise SdoAbortedError(ABORT_VALUE_RANGE)

    def _check_pdo_mapping(self, index: int, sub: int, value: int) -> None:
        kind, comm, mapping = self._pdo_objects(index)
        if not self.value(comm, 1) & PDO_INVALID:
            raise SdoAbortedError(ABORT_UNSUPPORTED_ACCESS)  # invalidate the PDO first
        if sub == 0:
            self._check_mapping(kind, mapping, value)
        elif self.value(mapping, 0) != 0:
            raise SdoAbortedError(ABORT_UNSUPPORTED_ACCESS)  # set the count to 0 first
        elif value:
            self._check_entry(kind, value)

    def _check_entry(self, kind: str, value: int) -> int:
        index, sub, bits = split_entry(value)
        try:
            var = self.variable(index, sub)
        except SdoAbortedError:
            raise SdoAbortedError(ABORT_NOT_EXIST) from None
        usable = var.writable if kind == "R" else var.readable
        if not var.pdo_mappable or not usable or bits != len(var):
            raise SdoAbortedError(ABORT_NOT_MAPPABLE)
        return bits

    def _check_mapping(self, kind: str, mapping: int, count: int) -> None:
        if count > 8 or (count and count not in self.od[mapping]):
            raise SdoAbortedError(ABORT_PDO_LENGTH)
        if sum(self._check_entry(kind, self.value(mapping, s))
               for s in range(1, count + 1)) > 64:
            raise SdoAbortedError(ABORT_PDO_LENGTH)

    def compile_pdos(self) -> None:
        """The valid PDOs as the object dictionary holds them now."""
        self.tpdos, self.rpdos = [], {}
        for comm in sorted(i for i in self.od.indices
                           if 0x1400 <= i <= 0x15FF or 0x1800 <= i <= 0x19FF):
            kind = "R" if comm < 0x1800 else "T"
            cob = self.value(comm, 1)
            count = self.value(comm + 0x200, 0)
            if cob & PDO_INVALID or not count:
                continue
            number = (comm & 0x1FF) + 1
            name = f"{self.name.upper()}_{kind}PDO{number}"
            entries = [self.value(comm + 0x200, s) for s in range(1, count + 1)]
            try:
                variables = mapped_variables(self.od, entries, name)
            except ConfigError as exc:
                self._event("pdo", f"{name} not usable: {exc}")
                continue
            pdo = compile_pdo(name, number, cob & 0x7FF, self.value(comm, 2), variables,
                              saturate=frozenset(v.name for v in variables))
            if kind == "R":
                self.rpdos[pdo.cob_id] = pdo
            else:
                self.tpdos.append(pdo)
