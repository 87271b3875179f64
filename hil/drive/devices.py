"""The two CANopen devices of the simulated plant on one bus: the servo drive and the
encoder, with their frames dispatched and their PDOs sent.

``Devices`` knows the COB-IDs as the object dictionaries hold them now (NMT 0x000, SYNC
0x1005, each device's SDO server 0x600 + id, the servo's RPDOs) and the TPDOs to send on
each SYNC, with a value getter per mapped object. It is rebuilt whenever a device changes
its NMT state or the master writes an object (a PDO mapping or a unit may have changed).

It receives the servo's RPDOs (CiA 301): an event-driven RPDO's entries are written at
once, a synchronous one's are kept until the next SYNC (``take_rpdo``), the one buffer a
received command waits in. Each entry is written through the servo's writer of its object,
the function an SDO download of that object goes through (``ServoDrive.writer``). A
heartbeat a device consumes (its 0x1016) goes to that device; another node's heartbeat (the
master's, when no device consumes it) is taken and ignored, as every CANopen node sees them;
one that is no heartbeat (CiA 301: 1 byte, an NMT state) is refused.
"""

from __future__ import annotations

from collections.abc import Callable

from hil.canopen.network import Network
from hil.canopen.od import DRIVE_UNITS, ENCODER_UNITS, Scaling, import_od
from hil.canopen.pdo import Pdo
from hil.canopen.cia301 import (NMT_PRE_OPERATIONAL, NMT_RESET_COMMUNICATION, NMT_RESET_NODE,
                                NMT_STATES, NMT_START, NMT_STOP, OPERATIONAL)
from hil.drive.encoder import RotaryEncoder
from hil.drive.servo import LIVE, ServoDrive
from hil.errors import FrameError

NMT_COMMANDS = frozenset({NMT_START, NMT_STOP, NMT_PRE_OPERATIONAL, NMT_RESET_NODE,
                          NMT_RESET_COMMUNICATION})


class Devices:
    """``on_frame(cob_id, data, now)`` takes every frame that is not the node's own;
    ``on_sync(data, now)`` goes to the drive node, ``reject(kind, text)`` counts an RPDO
    entry the servo refused (``rpdo_value``) and an SDO download it refused in its present
    state (``sdo_refused``); ``servo_hooks`` go to ``ServoDrive`` (``transitions``,
    ``switched_off``, ``timing``, ``delay_cycles``, ``watchdog_cycles``). ``rpdo_fresh``:
    an RPDO came since the last ``take_rpdo``; ``rpdo_synchronous``: the servo has a valid
    synchronous RPDO (one is then expected at every SYNC; an event-driven one comes when
    its data change)."""

    def __init__(self, network: Network, bus, send: Callable[[int, bytes], None],
                 event: Callable[[str, str], None], on_sync: Callable,
                 reject: Callable[[str, str], None], **servo_hooks):
        self._send = send
        self._on_sync, self._reject = on_sync, reject
        (drive_name, drive), (enc_name, enc) = network.node("drive"), network.node("encoder")
        self.servo = ServoDrive(drive_name, drive.node_id, import_od(network, drive), bus, send,
                                event, refused=lambda text: reject("sdo_refused", text),
                                **servo_hooks)
        self.encoder = RotaryEncoder(enc_name, enc.node_id, import_od(network, enc), bus, send,
                                     event)
        self.slaves = (self.servo, self.encoder)
        self.scaling: Scaling | None = None
        self._dispatch: dict[int, Callable[[bytes, float], None]] = {}
        self._tpdo_plan: list[tuple[Pdo, tuple[Callable[[], float], ...], int]] = []
        self._event_plan: list[tuple[Pdo, tuple[Callable[[], float], ...], float, float]] = []
        self._sync_count: dict[int, int] = {}
        self._last_sent: dict[int, tuple[float, bytes]] = {}
        self.own_ids: frozenset[int] = frozenset()
        self.sync_id = 0x080
        self.dirty = True
        self.rpdo_fresh = False
        self.rpdo_synchronous = False
        self._received: tuple | None = None  # (writes, values) of a synchronous RPDO
        self._window: list[tuple[int, str]] = []  # (COB-ID, name) of each synchronous
        #   RPDO received since the last SYNC

    def power_on(self) -> None:
        for s in self.slaves:
            s.boot()
        self.rebuild()

    # -- frames ------------------------------------------------------------------------
    def on_frame(self, cob_id: int, data: bytes, now: float) -> bool:
        """False for a frame no device takes (the caller counts it)."""
        handler = self._dispatch.get(cob_id)
        if handler is None:
            return False
        handler(data, now)
        return True

    def _nmt(self, data: bytes, now: float) -> None:
        """An NMT command (CiA 301: 2 bytes, a command specifier it defines): any other frame
        on 0x000 is refused (``FrameError``, counted), not handed to the slaves."""
        if len(data) != 2 or data[0] not in NMT_COMMANDS:
            raise FrameError(f"NMT frame {data.hex() or 'without data'}: not 2 bytes with a "
                             "CiA 301 command")
        if any([s.on_nmt(data) for s in self.slaves]):
            self.rebuild()

    def _sdo(self, slave) -> Callable[[bytes, float], None]:
        def handle(data: bytes, now: float) -> None:
            slave.on_sdo(data, now)
            self.dirty = True  # the next SYNC rebuilds: an object may have changed
        return handle

    def _heartbeat(self, node_id: int) -> Callable[[bytes, float], None]:
        def handle(data: bytes, now: float) -> None:
            _check_heartbeat(node_id, data)
            for s in self.slaves:
                s.on_heartbeat(node_id, now)
        return handle

    def _rpdo(self, pdo: Pdo) -> Callable[[bytes, float], None]:
        decode, servo = pdo.codec.decode, self.servo
        # each entry's writer looked up once per mapping, not once per frame
        writes = tuple((servo.writer(v.index), v.index, v.sub, v.index not in LIVE)
                       for v in pdo.variables)
        if pdo.synchronous:
            key = (pdo.cob_id, pdo.codec.name)

            def handle(data: bytes, now: float) -> None:  # acts at the next SYNC
                self._received = (writes, decode(data))  # a wrong length: FrameError, counted
                self._window.append(key)
                self.rpdo_fresh = True
        else:
            def handle(data: bytes, now: float) -> None:
                values = decode(data)
                self.rpdo_fresh = True
                self._write(writes, values)
        return handle

    def take_rpdo(self, slots: int = 1, judged: bool = True) -> None:
        """At a SYNC taken for ``slots`` SYNC slots (the lost ones included): the synchronous
        RPDO received since the last one acts now. A master sends one per slot: more of one
        RPDO in a ``judged`` window are counted ``rpdo_forged`` (``_forged``). The drive node
        judges every window but the one that ends the scenario: the master's stop sequence puts
        Quick stop over its last cycle's command before that SYNC."""
        if judged and len(self._window) > slots:
            self._forged(slots)
        self._window.clear()
        if self._received is not None:
            self._write(*self._received)
            self._received = None
        self.rpdo_fresh = False

    def _forged(self, slots: int) -> None:
        """More synchronous RPDOs of one COB-ID in a SYNC window than it has slots: a second
        source's or a duplicate (a CAN frame names no sender: the window tells). As a CiA 301
        device's buffer of a synchronous RPDO, the last one received before the SYNC acts;
        each one beyond the slots is counted and, the first ten, reported."""
        for key in sorted(set(self._window)):
            (cob_id, name), n = key, self._window.count(key)
            for _ in range(n - slots):
                self._reject("rpdo_forged", f"{name} (0x{cob_id:03X}): {n} in one SYNC window "
                             f"of {slots} slot(s), a second source's or a duplicate: the last "
                             "one acts")

    def _write(self, writes, values) -> None:
        """An RPDO's entries, each as an SDO download of its object would be written."""
        store = self.servo.store
        for (write, index, sub, stored), value in zip(writes, values):
            try:
                write(sub, value)
                if stored:
                    store(index, sub, value)
            except Exception as exc:  # noqa: BLE001 - an SdoAbortedError: refused
                self._reject("rpdo_value", f"0x{index:04X} = {value}: {exc}")
            if stored:
                self.dirty = True  # a unit or a mapping may have changed

    # -- configuration -----------------------------------------------------------------
    def rebuild(self) -> None:
        """Dispatch, TPDO plan, units and own COB-IDs from the objects as they are now."""
        servo, enc = self.servo, self.encoder
        for s in self.slaves:
            if s.nmt_state == OPERATIONAL and self.dirty:
                s.compile_pdos()
        self.sync_id = servo.value(0x1005) & 0x7FF
        dispatch = {0x000: self._nmt, self.sync_id: lambda data, now: self._on_sync(data, now)}
        for s in self.slaves:
            dispatch[s.sdo_cob_id] = self._sdo(s)
        for cob_id, pdo in servo.rpdos.items():
            dispatch[cob_id] = self._rpdo(pdo)
        self.rpdo_synchronous = any(pdo.synchronous for pdo in servo.rpdos.values())
        for node_id in {n for s in self.slaves for n in s.consumed_heartbeats()}:
            dispatch.setdefault(0x700 + node_id, self._heartbeat(node_id))
        mine = {s.node_id for s in self.slaves}
        for node_id in set(range(1, 128)) - mine:  # the others': seen, not consumed
            dispatch.setdefault(0x700 + node_id, lambda data, now, n=node_id:
                                _check_heartbeat(n, data))
        self._dispatch = dispatch
        self.scaling = Scaling.from_objects(
            {n: servo.value(i, s) for n, (i, s) in DRIVE_UNITS.items()},
            {n: enc.value(i, s) for n, (i, s) in ENCODER_UNITS.items()})
        getters = {servo: self._servo_getters(), enc: self._encoder_getters()}
        plan = [(s, pdo, tuple(getters[s].get(v.index, self._stored(s, v))
                               for v in pdo.variables)) for s in self.slaves for pdo in s.tpdos]
        self._tpdo_plan = [(pdo, g, pdo.transmission) for _, pdo, g in plan
                           if pdo.transmission <= 240]
        # event-driven (254, 255): on a change of the data, at most every inhibit time
        # (0x18xx:3, 100 us), and at least every event timer (0x18xx:5, ms)
        self._event_plan = [(pdo, g, self._comm(s, pdo, 3) * 1e-4, self._comm(s, pdo, 5) * 1e-3)
                            for s, pdo, g in plan if pdo.transmission > 240]
        own = {0x700 + s.node_id for s in self.slaves} | {0x80 + s.node_id for s in self.slaves}
        own |= {0x580 + s.node_id for s in self.slaves} | {p.cob_id for s in self.slaves
                                                           for p in s.tpdos}
        self.own_ids = frozenset(own)
        self.dirty = False

    @property
    def event_driven(self) -> bool:
        return bool(self._event_plan)

    def _servo_getters(self) -> dict[int, Callable[[], float]]:
        s = self.servo
        return {0x6041: lambda: s.statusword, 0x6064: lambda: s.position_increments,
                0x606C: lambda: s.velocity_increments_s,
                0x6077: lambda: s.torque_permille, 0x6061: lambda: s.mode,
                0x603F: lambda: s.error_code, 0x6071: lambda: s.target_permille,
                0x2000: lambda: s.sync_counter}

    def _encoder_getters(self) -> dict[int, Callable[[], float]]:
        e = self.encoder
        return {0x6004: e.position_value, 0x2000: lambda: e.sync_counter}

    @staticmethod
    def _comm(slave, pdo: Pdo, sub: int) -> int:
        comm = 0x1800 + pdo.number - 1
        return slave.value(comm, sub) if sub in slave.od[comm] else 0

    @staticmethod
    def _stored(slave, var) -> Callable[[], float]:
        return lambda: slave.value(var.index, var.sub)

    # -- cyclic ------------------------------------------------------------------------
    def send_tpdos(self) -> None:
        """The synchronous TPDOs due at this SYNC (transmission type n: every n-th SYNC,
        0: every SYNC), encoded first, then sent in one go (``more``: the master wakes once
        for all of them)."""
        count = self._sync_count
        due = []
        for pdo, getters, every in self._tpdo_plan:
            if every > 1:
                c = count.get(pdo.cob_id, 0) + 1
                count[pdo.cob_id] = c % every
                if c % every:
                    continue
            due.append((pdo.cob_id, pdo.codec.encode(*[g() for g in getters])))
        send, last = self._send, len(due) - 1
        for i, (cob_id, data) in enumerate(due):
            send(cob_id, data, i < last)

    def send_event_tpdos(self, now: float) -> float:
        """The event-driven TPDOs whose data changed or whose event timer ran out; returns
        when the next event timer runs out (inf if none)."""
        due = float("inf")
        last = self._last_sent
        for pdo, getters, inhibit, timer in self._event_plan:
            data = pdo.codec.encode(*[g() for g in getters])
            t, old = last.get(pdo.cob_id, (-float("inf"), None))
            if (data != old and now - t >= inhibit) or (timer and now - t >= timer):
                self._send(pdo.cob_id, data)
                last[pdo.cob_id] = t = now, data
                t = now
            if timer:
                due = min(due, t + timer)
        return due

    def poll(self, now: float) -> float:
        """Heartbeats and event timers due now; returns when the next one is due."""
        due = min(s.poll(now) for s in self.slaves)
        return min(due, self.send_event_tpdos(now)) if self._event_plan else due


def _check_heartbeat(node_id: int, data: bytes) -> None:
    """CiA 301: a heartbeat (or boot-up) is 1 byte, an NMT state."""
    if len(data) != 1 or data[0] not in NMT_STATES:
        raise FrameError(f"heartbeat of node {node_id}: {data.hex() or 'no data'}, not 1 byte "
                         "with an NMT state (CiA 301)", value=bytes(data))
