"""The simulated servo drive as a CANopen device: CiA 402, cyclic synchronous torque, for a
linear axis (the "torque" objects carry force).

What the objects mean (``configs/canopen/crane_drive.eds``):

- 0x6040 controlword / 0x6041 statusword: the CiA 402 state machine (``cia402.py``), by RPDO
  or SDO; a new Disable voltage to a switched-on drive is the end of a master's stop
  sequence (``switched_off``);
- 0x6060 modes of operation: only 10 (cyclic synchronous torque) is supported (0x6502 bit 9),
  0 (no mode) is accepted; 0x6061 shows the mode in effect. The drive applies force only in
  OPERATION ENABLED with mode 10;
- 0x6071 target torque, 0x6072 max torque, 0x6077 torque actual value: per mille of 0x6076
  (rated force, mN). The applied force is the target clipped to +-0x6072;
- 0x6064 position actual value: encoder increments (see ``hil.canopen.od``); 0x606C
  velocity actual value: increments per second (the plant's x_dot in the same unit);
- 0x6041 bit 12 (CST): 1 "drive follows the command value" while OPERATION ENABLED in
  mode 10, 0 "target value ignored" otherwise (``SW_DRIVE_FOLLOWS``);
- 0x6007 abort connection option code (1 fault, 2 disable voltage, 3 quick stop, 0 nothing)
  when the NMT state leaves OPERATIONAL while enabled; 0x605A quick stop option code: 5..8,
  the drive stays in QUICK STOP ACTIVE (the only behaviour it implements);
- 0x603F error code, with an EMCY on each fault and an EMCY 0x0000 on fault reset (the
  codes: docs/canopen.md);
- 0x1006 communication cycle period (CiA 301, us): the SYNC period the drive expects
  (``timing``); 0, the EDS default, is CiA 301's "not used": no period is expected;
- 0x1016 consumer heartbeat time (``hil.canopen.slave``): the master's heartbeat lost while
  enabled is a loss of connection, handled as 0x6007 says (1: fault, EMCY 0x8130);
- manufacturer objects: 0x2000 the counter of the SYNC the TPDO answers (stale detection);
  0x2001 1 = steps the plant once per SYNC (lockstep capable; const); 0x2002 SYNC loss and
  0x2003 RPDO timeout, in SYNC periods (``hil.drive.watchdog``; 0: off; their defaults
  are the scenario's ``drive.watchdog_cycles``, written at power-on and reset node).

An object written means the same whichever way it came: an SDO download (``write_object``,
from the SDO server) and an RPDO entry go through the one table of writers,
``writer(index)``. The servo receives its RPDOs itself (CiA 301): ``rpdo_handler(pdo)`` is
what the drive node calls with an RPDO's data; an event-driven RPDO's entries are written at
once, a synchronous one's wait in ``rpdo`` (the one buffer a received command waits in)
until the next SYNC (``take_rpdo``): one call from the received frame to the target. The
objects the drive holds itself (``LIVE``: the controlword, the target) are answered live on
SDO upload and not stored; the others are stored after their writer accepted them.

One exception, the objects a master sets before it enables the drive (``MASTERS``: the mode,
the max torque, the SYNC period, the units of force and position): while the power stage is
on (``POWERED``: OPERATION ENABLED, and QUICK STOP ACTIVE, which Enable operation leaves for
OPERATION ENABLED directly), an SDO download that would change one is refused with abort
0x08000022 (CiA 301 table 22: "data cannot be transferred or stored because of the present
device state"), reported by ``refused(text)``. The SDO server takes any client on the bus (a
foreign tool's 0x6060 := 0 made the drive apply 0 N for 3,802 cycles while the run said
``completed``); an RPDO is the channel the master mapped, and stays its own to use. In any
other state the write is taken (a CiA 402 master sets the mode before enabling).
"""

from __future__ import annotations

from collections.abc import Callable

from canopen.sdo import SdoAbortedError

from hil.canopen.cia301 import (ABORT_DEVICE_STATE, ABORT_VALUE_HIGH, ABORT_VALUE_LOW,
                                ABORT_VALUE_RANGE, EMCY_COMMUNICATION, EMCY_HEARTBEAT,
                                ERROR_REGISTER_COMMUNICATION, OPERATIONAL)
from hil.canopen.cia402 import (MODE_BITS, MODE_CST, SW_DRIVE_FOLLOWS, SWITCHED_ON_STATES, Cia402,
                                Command, State, command_from_controlword)
from hil.canopen.pdo import Pdo
from hil.canopen.slave import Slave
from hil.plant.effects import CommandDelay

LIVE = frozenset({0x6040, 0x6071})  # held by the drive: read live, never stored
TIMING = (0x1006, 0x2002, 0x2003)  # the period expected, SYNC loss, RPDO timeout
# What a master set before enabling the drive: no SDO download changes it while POWERED. A
# new unit would change the force applied with 0x6077 still reporting the target (in the new
# unit), which no master can see.
MASTERS = {0x6060: "mode of operation", 0x6072: "max torque",
           0x1006: "communication cycle period", 0x6076: "rated torque, the unit of force",
           0x608F: "position encoder resolution", 0x6092: "feed constant"}
POWERED = (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE)


class RpdoBuffer:
    """The servo's synchronous RPDO since the last SYNC: ``received`` (its writes and
    values: the last one acts), ``window`` (COB-ID, name) of each one received, ``fresh``: an
    RPDO (of either kind) came since the last ``take_rpdo``."""

    __slots__ = ("received", "window", "fresh")

    def __init__(self):
        self.received: tuple | None = None
        self.window: list[tuple[int, str]] = []
        self.fresh = False


class ServoDrive(Slave):
    """The CiA 402 objects of the trolley drive; the node loop (``hil.drive.node``) runs the
    physics and tells it ``position_increments`` and ``torque_permille`` at each SYNC.

    The target torque enters by ``writer(0x6071)`` only and is held in ``target_permille``;
    ``target_in_effect()`` gives the one in effect at this SYNC, ``drive.delay_cycles - 1``
    SYNCs old. Hooks: ``transitions(list)`` for each CiA 402 move, ``switched_off()`` for a
    new Disable voltage to a switched-on drive, ``timing(period_us, sync_loss, rpdo_timeout)``
    when 0x1006, 0x2002 or 0x2003 is written or reset, ``refused(text)`` for an SDO download
    refused in the present state (``MASTERS``), ``reject(kind, text)`` for an RPDO entry
    refused or an RPDO forged, ``changed()`` when an RPDO wrote a stored object (a unit or a
    mapping may have changed). ``watchdog_cycles``: what 0x2002 and 0x2003 hold after
    power-on and reset node (the scenario's)."""

    def __init__(self, *args, transitions=None, switched_off=None, timing=None, refused=None,
                 reject=None, changed=None, delay_cycles: int = 1, watchdog_cycles: int = 3,
                 **kwargs):
        nothing = (lambda *a: None)
        self._transitions = transitions or nothing
        self._switched_off = switched_off or nothing
        self._timing = timing or nothing
        self._refused = refused or nothing
        self._reject = reject or nothing
        self._changed = changed or nothing
        self.rpdo = RpdoBuffer()
        self._watchdog_cycles = watchdog_cycles
        self._writers = {0x6040: self._write_controlword, 0x6060: self._write_mode,
                         0x6071: self._write_target, 0x6072: self._write_max_torque,
                         0x6007: self._write_abort_option, 0x605A: self._write_quick_stop_option,
                         0x6076: self._write_rated_torque, 0x608F: self._write_position_unit,
                         0x6092: self._write_position_unit,
                         **{i: self._timing_writer(i) for i in TIMING}}
        super().__init__(*args, **kwargs)
        self._delay = CommandDelay(delay_cycles - 1)  # the targets held after the first
        self.sm = Cia402()            # made again, with its transitions recorded, at boot
        self._restart()
        self.position_increments = 0.0  # 0x6064, set by the node at each SYNC
        self.velocity_increments_s = 0.0  # 0x606C
        self.torque_permille = 0.0      # 0x6077
        self.sync_counter = 0           # 0x2000

    def on_reset(self, application: bool) -> None:
        if application:
            self.sm = Cia402()
            self._transitions(self.sm.start_transitions)
            self._restart()
        self._timing(*self._timing_values())  # a reset of either kind restores 0x1006

    def _restart(self) -> None:
        """The application's objects back to their defaults (construction, reset node); the
        watchdog's objects to the scenario's."""
        for index in (0x2002, 0x2003):
            if index in self.od:
                self.store(index, 0, min(self._watchdog_cycles, 0xFFFF))  # UNSIGNED16
        self.controlword_value = self.value(0x6040)
        self.target_permille = 0
        self._delay.clear()
        self.error_code = 0
        self.mode = self.value(0x6060)
        self.max_permille = self.value(0x6072)

    @property
    def force_enabled(self) -> bool:
        return self.sm.force_enabled and self.mode == MODE_CST

    @property
    def statusword(self) -> int:
        """0x6041: the state machine's, with bit 12 of the cyclic mode (CiA 402)."""
        sw = self.sm.statusword
        return sw | SW_DRIVE_FOLLOWS if self.force_enabled else sw

    def target_in_effect(self) -> int:
        """The target [per mille] in effect at this SYNC: the one written ``delay_cycles``
        - 1 SYNCs ago (called once per SYNC while enabled)."""
        return self._delay.push(self.target_permille)

    def forget_targets(self) -> None:
        """No force enabled: the targets held are dropped (enabled again, none from before)."""
        self._delay.clear()

    def controlword(self, value: int) -> None:
        """The drive's own controlword (NMT's abort option 0x6007): no end of a run."""
        before = self.sm.state
        self._transitions(self.sm.apply_controlword(value))
        if before is State.FAULT and self.sm.state is not State.FAULT:
            self.error_code = 0
            self.store(0x1001, 0, 0)
            self.emcy(0x0000, 0)  # error reset

    def fault(self, code: int, reason: str) -> None:
        """A fault: FAULT REACTION ACTIVE, then FAULT (the reaction is the node's)."""
        trs = self.sm.fault(reason)
        if not trs:
            return
        self._transitions(trs)
        self.error_code = code
        self.store(0x1001, 0, ERROR_REGISTER_COMMUNICATION)
        self.emcy(code, ERROR_REGISTER_COMMUNICATION)
        self._transitions(self.sm.fault_reaction_done())

    # -- RPDOs (CiA 301) ----------------------------------------------------------------
    def rpdo_handler(self, pdo: Pdo) -> Callable[[bytes, float], None]:
        """``handle(data, now)`` of an RPDO of this mapping: a synchronous one is kept until
        the next SYNC, an event-driven one written at once. Each entry's writer is looked up
        once per mapping, not once per frame; a wrong length raises ``FrameError``."""
        decode, buf, write = pdo.codec.decode, self.rpdo, self._write_rpdo
        writes = tuple((self.writer(v.index), v.index, v.sub, v.index not in LIVE)
                       for v in pdo.variables)
        if pdo.synchronous:
            key = (pdo.cob_id, pdo.codec.name)

            def handle(data: bytes, now: float) -> None:  # acts at the next SYNC
                buf.received = (writes, decode(data))
                buf.window.append(key)
                buf.fresh = True
        else:
            def handle(data: bytes, now: float) -> None:
                values = decode(data)
                buf.fresh = True
                write(writes, values)
        return handle

    def take_rpdo(self, slots: int = 1, judged: bool = True) -> None:
        """At a SYNC taken for ``slots`` SYNC slots (the lost ones included): the synchronous
        RPDO received since the last one acts now. A master sends one per slot: more of one
        RPDO in a ``judged`` window are counted ``rpdo_forged`` (``_forged``). The drive node
        judges every window but the one that ends the scenario: the master's stop sequence puts
        Quick stop over its last cycle's command before that SYNC."""
        buf = self.rpdo
        if judged and len(buf.window) > slots:
            self._forged(slots)
        buf.window.clear()
        if buf.received is not None:
            self._write_rpdo(*buf.received)
            buf.received = None
        buf.fresh = False

    def _forged(self, slots: int) -> None:
        """More synchronous RPDOs of one COB-ID in a SYNC window than it has slots: a second
        source's or a duplicate (a CAN frame names no sender: the window tells). As a CiA 301
        device's buffer of a synchronous RPDO, the last one received before the SYNC acts;
        each one beyond the slots is counted and, the first ten, reported."""
        window = self.rpdo.window
        for key in sorted(set(window)):
            (cob_id, name), n = key, window.count(key)
            for _ in range(n - slots):
                self._reject("rpdo_forged", f"{name} (0x{cob_id:03X}): {n} in one SYNC window "
                             f"of {slots} slot(s), a second source's or a duplicate: the last "
                             "one acts")

    def _write_rpdo(self, writes, values) -> None:
        """An RPDO's entries, each as an SDO download of its object would be written."""
        for (write, index, sub, stored), value in zip(writes, values):
            try:
                write(sub, value)
                if stored:
                    self.store(index, sub, value)
            except Exception as exc:  # noqa: BLE001 - an SdoAbortedError: refused
                self._reject("rpdo_value", f"0x{index:04X} = {value}: {exc}")
            if stored:
                self._changed()  # a unit or a mapping may have changed

    # -- the object dictionary ---------------------------------------------------------
    def read_object(self, index: int, sub: int):
        return {0x6041: lambda: self.statusword, 0x6061: lambda: self.mode,
                0x6064: lambda: round(self.position_increments),
                0x606C: lambda: _int32(self.velocity_increments_s),
                0x6077: lambda: max(-32768, min(32767, round(self.torque_permille))),
                0x6040: lambda: self.controlword_value,
                0x6071: lambda: self.target_permille, 0x603F: lambda: self.error_code,
                0x2000: lambda: self.sync_counter}.get(index, lambda: None)()

    def writer(self, index: int):
        """What a write of object ``index`` does: ``writer(sub, value)`` checks it (raises
        ``SdoAbortedError``) and acts on it. Objects without a meaning here only store."""
        return self._writers.get(index, _store_only)

    def write_object(self, index: int, sub: int, value) -> None:
        """An SDO download, before the SDO server stores the value; one that would change an
        object of ``MASTERS`` while ``POWERED`` is refused (abort 0x08000022)."""
        if index in MASTERS and self.sm.state in POWERED and value != self.value(index, sub):
            self._refused(f"{self.name}: SDO write 0x{index:04X}:{sub} := {value} "
                          f"({MASTERS[index]}) in {self.sm.state.name}: refused, abort "
                          f"0x{ABORT_DEVICE_STATE:08X}; it stays {self.value(index, sub)}")
            raise SdoAbortedError(ABORT_DEVICE_STATE)
        self._writers.get(index, _store_only)(sub, value)

    def _write_controlword(self, sub: int, value: int) -> None:
        new, self.controlword_value = value != self.controlword_value, value
        was = self.sm.state
        self.controlword(value)
        # a master's stop sequence ends with Disable voltage to a switched-on drive (to a
        # drive in FAULT it re-arms Fault reset: a recovery)
        if (new and was in SWITCHED_ON_STATES
                and command_from_controlword(value) is Command.DISABLE_VOLTAGE):
            self._switched_off()

    def _write_target(self, sub: int, value: int) -> None:
        self.target_permille = value

    def _write_mode(self, sub: int, value: int) -> None:
        """0x6060: only the modes 0x6502 lists (and 0, no mode)."""
        if value != 0 and not (value in MODE_BITS
                               and self.value(0x6502) >> MODE_BITS[value] & 1):
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        self.mode = value

    def _write_max_torque(self, sub: int, value: int) -> None:
        if value > 0x7FFF:
            raise SdoAbortedError(ABORT_VALUE_HIGH)
        self.max_permille = value

    @staticmethod
    def _write_abort_option(sub: int, value: int) -> None:
        if not 0 <= value <= 3:
            raise SdoAbortedError(ABORT_VALUE_RANGE)

    @staticmethod
    def _write_quick_stop_option(sub: int, value: int) -> None:
        if not 5 <= value <= 8:
            raise SdoAbortedError(ABORT_VALUE_RANGE)

    @staticmethod
    def _write_rated_torque(sub: int, value: int) -> None:
        if value == 0:  # a unit of zero
            raise SdoAbortedError(ABORT_VALUE_LOW)

    @staticmethod
    def _write_position_unit(sub: int, value: int) -> None:
        """0x608F, 0x6092: sub 1 and 2 are a ratio's terms, never zero."""
        if sub in (1, 2) and value == 0:
            raise SdoAbortedError(ABORT_VALUE_LOW)

    def _timing_writer(self, index: int):
        """0x1006, 0x2002, 0x2003: the watchdog's timing with the new value (the writer runs
        before the value is stored)."""
        def write(sub: int, value: int) -> None:
            self._timing(*(value if i == index else v
                           for i, v in zip(TIMING, self._timing_values())))
        return write

    def _timing_values(self) -> tuple[int, int, int]:
        """0x1006, 0x2002, 0x2003 as they are (an EDS without the last two: the scenario's)."""
        return tuple(self.value(i) if i in self.od else self._watchdog_cycles
                     for i in TIMING)

    def on_nmt_change(self, old: int, new: int) -> None:
        if old == OPERATIONAL:
            self._connection_lost(EMCY_COMMUNICATION, "NMT left OPERATIONAL while enabled")

    def on_heartbeat_lost(self, node_id: int, time_ms: int) -> None:
        self._connection_lost(EMCY_HEARTBEAT, f"no heartbeat of node {node_id} for "
                                              f"{time_ms} ms (0x1016) while enabled")

    def _connection_lost(self, code: int, why: str) -> None:
        """0x6007: what losing the master's connection does while enabled (CiA 402)."""
        if self.sm.state is not State.OPERATION_ENABLED:
            return
        option = self.value(0x6007)
        if option == 1:
            self.fault(code, f"{why} (0x6007 = 1)")
        elif option == 2:
            self.controlword(0x00)   # disable voltage
        elif option == 3:
            self.controlword(0x02)   # quick stop


def _int32(value: float) -> int:
    return max(-(1 << 31), min((1 << 31) - 1, round(value)))


def _store_only(sub: int, value) -> None:
    """An object the drive gives no meaning of its own: the stored value is all it is."""
