"""The two CANopen devices of the simulated plant on one bus: the servo drive and the
encoder, with their frames dispatched and their PDOs sent.

``Devices`` knows the COB-IDs as the object dictionaries hold them now (NMT 0x000, SYNC
0x1005, each device's SDO server 0x600 + id, the servo's RPDOs) and the TPDOs to send on
each SYNC, with a value getter per mapped object. It is rebuilt whenever a device changes
its NMT state or the master writes an object (a PDO mapping or a unit may have changed).

Its ``dispatch`` maps each COB-ID to the handler of its frames, which the drive node calls
itself: an RPDO goes straight to the servo's handler of that mapping
(``ServoDrive.rpdo_handler``, which keeps a synchronous one until the next SYNC), a SYNC
straight to the node. A heartbeat a device consumes (its 0x1016) goes to that device;
another node's heartbeat (the master's, when no device consumes it) is taken and ignored, as
every CANopen node sees them; one that is no heartbeat (CiA 301: 1 byte, an NMT state) is
refused.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from hil.canopen.network import Network
from hil.canopen.od import DRIVE_UNITS, ENCODER_UNITS, Scaling, import_od
from hil.canopen.pdo import Pdo
from hil.canopen.cia301 import (NMT_PRE_OPERATIONAL, NMT_RESET_COMMUNICATION, NMT_RESET_NODE,
                                NMT_STATES, NMT_START, NMT_STOP, OPERATIONAL)
from hil.drive.encoder import RotaryEncoder
from hil.drive.servo import ServoDrive
from hil.errors import FrameError

NMT_COMMANDS = frozenset({NMT_START, NMT_STOP, NMT_PRE_OPERATIONAL, NMT_RESET_NODE,
                          NMT_RESET_COMMUNICATION})


class Devices:
    """``dispatch[cob_id](data, now)`` takes every frame that is not the node's own (a COB-ID
    missing from it: no device takes it); ``on_sync(data, now)`` goes to the drive node,
    ``reject(kind, text)`` counts an RPDO entry the servo refused (``rpdo_value``), an RPDO
    forged (``rpdo_forged``) and an SDO download it refused in its present state
    (``sdo_refused``); ``servo_hooks`` go to ``ServoDrive`` (``transitions``,
    ``switched_off``, ``timing``, ``delay_cycles``, ``watchdog_cycles``).
    ``rpdo_synchronous``: the servo has a valid synchronous RPDO (one is then expected at
    every SYNC; an event-driven one comes when its data change)."""

    def __init__(self, network: Network, bus, send: Callable[[int, bytes], None],
                 event: Callable[[str, str], None], on_sync: Callable,
                 reject: Callable[[str, str], None], **servo_hooks):
        self._send = send
        self._on_sync = on_sync
        (drive_name, drive), (enc_name, enc) = network.node("drive"), network.node("encoder")
        self.servo = ServoDrive(drive_name, drive.node_id, import_od(network, drive), bus, send,
                                event, refused=lambda text: reject("sdo_refused", text),
                                reject=reject, changed=self._changed, **servo_hooks)
        self.encoder = RotaryEncoder(enc_name, enc.node_id, import_od(network, enc), bus, send,
                                     event)
        self.slaves = (self.servo, self.encoder)
        self.scaling: Scaling | None = None
        self.dispatch: dict[int, Callable[[bytes, float], None]] = {}
        self._tpdo_plan: list[tuple[Pdo, tuple[Callable[[], float], ...], int]] = []
        self._event_plan: list[tuple[Pdo, tuple[Callable[[], float], ...], float, float]] = []
        self._sync_count: dict[int, int] = {}
        self._last_sent: dict[int, tuple[float, bytes]] = {}
        self.own_ids: frozenset[int] = frozenset()
        self.sync_id = 0x080
        self.dirty = True
        self.rpdo_synchronous = False
        self._poll_due = -math.inf  # when a heartbeat is next due (``poll``)

    def power_on(self) -> None:
        for s in self.slaves:
            s.boot()
        self.rebuild()

    def _moved(self) -> None:
        """A frame may have moved a heartbeat's time (an NMT command, an SDO write of 0x1016
        or 0x1017, a heartbeat consumed): the next ``poll`` asks the slaves again."""
        self._poll_due = -math.inf

    # -- frames ------------------------------------------------------------------------
    def _nmt(self, data: bytes, now: float) -> None:
        """An NMT command (CiA 301: 2 bytes, a command specifier it defines): any other frame
        on 0x000 is refused (``FrameError``, counted), not handed to the slaves."""
        if len(data) != 2 or data[0] not in NMT_COMMANDS:
            raise FrameError(f"NMT frame {data.hex() or 'without data'}: not 2 bytes with a "
                             "CiA 301 command")
        self._moved()
        if any([s.on_nmt(data) for s in self.slaves]):
            self.rebuild()

    def _sdo(self, slave) -> Callable[[bytes, float], None]:
        def handle(data: bytes, now: float) -> None:
            slave.on_sdo(data, now)
            self.dirty = True  # the next SYNC rebuilds: an object may have changed
            self._moved()
        return handle

    def _heartbeat(self, node_id: int) -> Callable[[bytes, float], None]:
        def handle(data: bytes, now: float) -> None:
            _check_heartbeat(node_id, data)
            for s in self.slaves:
                s.on_heartbeat(node_id, now)
            self._moved()
        return handle

    def _changed(self) -> None:
        """The servo stored an object an RPDO wrote: the next SYNC rebuilds."""
        self.dirty = True
        self._moved()

    # -- configuration -----------------------------------------------------------------
    def rebuild(self) -> None:
        """Dispatch, TPDO plan, units and own COB-IDs from the objects as they are now."""
        servo, enc = self.servo, self.encoder
        self._moved()
        for s in self.slaves:
            if s.nmt_state == OPERATIONAL and self.dirty:
                s.compile_pdos()
        self.sync_id = servo.value(0x1005) & 0x7FF
        dispatch = {0x000: self._nmt, self.sync_id: self._on_sync}
        for s in self.slaves:
            dispatch[s.sdo_cob_id] = self._sdo(s)
        for cob_id, pdo in servo.rpdos.items():
            dispatch[cob_id] = servo.rpdo_handler(pdo)
        self.rpdo_synchronous = any(pdo.synchronous for pdo in servo.rpdos.values())
        for node_id in {n for s in self.slaves for n in s.consumed_heartbeats()}:
            dispatch.setdefault(0x700 + node_id, self._heartbeat(node_id))
        mine = {s.node_id for s in self.slaves}
        for node_id in set(range(1, 128)) - mine:  # the others': seen, not consumed
            dispatch.setdefault(0x700 + node_id, lambda data, now, n=node_id:
                                _check_heartbeat(n, data))
        self.dispatch = dispatch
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
        """Heartbeats and event timers due now; returns when the next one is due. The slaves
        are asked only once that time has come (or a frame moved it: ``_moved``): between
        two frames the drive asks twice a cycle, and 0x1017, 0x1016 and the NMT state, all
        a heartbeat's time depends on, change only with a frame."""
        if now >= self._poll_due:
            self._poll_due = min(s.poll(now) for s in self.slaves)
        return (min(self._poll_due, self.send_event_tpdos(now)) if self._event_plan
                else self._poll_due)


def _check_heartbeat(node_id: int, data: bytes) -> None:
    """CiA 301: a heartbeat (or boot-up) is 1 byte, an NMT state."""
    if len(data) != 1 or data[0] not in NMT_STATES:
        raise FrameError(f"heartbeat of node {node_id}: {data.hex() or 'no data'}, not 1 byte "
                         "with an NMT state (CiA 301)", value=bytes(data))
