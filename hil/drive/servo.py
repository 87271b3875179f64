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
- 0x6064 position actual value: encoder increments (see ``hil.canopen.od``);
- 0x6007 abort connection option code (1 fault, 2 disable voltage, 3 quick stop, 0 nothing)
  when the NMT state leaves OPERATIONAL while enabled; 0x605A quick stop option code: 5..8,
  the drive stays in QUICK STOP ACTIVE (the only behaviour it implements);
- 0x603F error code, with an EMCY on each fault and an EMCY 0x0000 on fault reset;
- 0x1006 communication cycle period (CiA 301, us): the SYNC period the drive expects
  (``sync_period``); 0, the EDS default, is CiA 301's "not used": no period is expected;
- 0x2000 (manufacturer): the counter of the SYNC the TPDO answers, for stale detection.

An object written means the same whichever way it came: an SDO download (``write_object``,
from the SDO server) and an RPDO entry (``hil.drive.devices``) go through the one table of
writers, ``writer(index)``. The objects the drive holds itself (``LIVE``: the
controlword, the target) are answered live on SDO upload and not stored; the others are
stored after their writer accepted them.
"""

from __future__ import annotations

from canopen.sdo import SdoAbortedError

from hil.canopen.cia301 import (ABORT_VALUE_HIGH, ABORT_VALUE_LOW, ABORT_VALUE_RANGE,
                                EMCY_COMMUNICATION, EMCY_SYNC_LOST, ERROR_REGISTER_COMMUNICATION,
                                OPERATIONAL)
from hil.canopen.cia402 import (MODE_BITS, MODE_CST, SWITCHED_ON_STATES, Cia402, Command,
                                State, command_from_controlword)
from hil.canopen.slave import Slave
from hil.plant.effects import CommandDelay

LIVE = frozenset({0x6040, 0x6071})  # held by the drive: read live, never stored


class ServoDrive(Slave):
    """The CiA 402 objects of the trolley drive; the node loop (``hil.drive.node``) runs the
    physics and tells it ``position_increments`` and ``torque_permille`` at each SYNC.

    The target torque enters by ``writer(0x6071)`` only and is held in ``target_permille``;
    ``target_in_effect()`` gives the one in effect at this SYNC, ``drive.delay_cycles - 1``
    SYNCs old. Hooks: ``transitions(list)`` for each CiA 402 move, ``switched_off()`` for a
    new Disable voltage to a switched-on drive, ``sync_period(us)`` when 0x1006 is written
    or reset."""

    def __init__(self, *args, transitions=None, switched_off=None, sync_period=None,
                 delay_cycles: int = 1, **kwargs):
        nothing = (lambda *a: None)
        self._transitions = transitions or nothing
        self._switched_off = switched_off or nothing
        self._sync_period = sync_period or nothing
        self._writers = {0x6040: self._write_controlword, 0x6060: self._write_mode,
                         0x6071: self._write_target, 0x6072: self._write_max_torque,
                         0x6007: self._write_abort_option, 0x605A: self._write_quick_stop_option,
                         0x6076: self._write_rated_torque, 0x608F: self._write_position_unit,
                         0x6092: self._write_position_unit, 0x1006: self._write_cycle_period}
        super().__init__(*args, **kwargs)
        self._delay = CommandDelay(delay_cycles - 1)  # the targets held after the first
        self.sm = Cia402()            # made again, with its transitions recorded, at boot
        self._restart()
        self.position_increments = 0.0  # 0x6064, set by the node at each SYNC
        self.torque_permille = 0.0      # 0x6077
        self.sync_counter = 0           # 0x2000

    def on_reset(self, application: bool) -> None:
        if application:
            self.sm = Cia402()
            self._transitions(self.sm.start_transitions)
            self._restart()
        self._sync_period(self.value(0x1006))  # a reset of either kind restores 0x1006

    def _restart(self) -> None:
        """The application's objects back to their defaults (construction, reset node)."""
        self.controlword_value = self.value(0x6040)
        self.target_permille = 0
        self._delay.clear()
        self.error_code = 0
        self.mode = self.value(0x6060)
        self.max_permille = self.value(0x6072)

    @property
    def force_enabled(self) -> bool:
        return self.sm.force_enabled and self.mode == MODE_CST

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

    # -- the object dictionary ---------------------------------------------------------
    def read_object(self, index: int, sub: int):
        return {0x6041: lambda: self.sm.statusword, 0x6061: lambda: self.mode,
                0x6064: lambda: round(self.position_increments),
                0x6077: lambda: max(-32768, min(32767, round(self.torque_permille))),
                0x6040: lambda: self.controlword_value,
                0x6071: lambda: self.target_permille, 0x603F: lambda: self.error_code,
                0x2000: lambda: self.sync_counter}.get(index, lambda: None)()

    def writer(self, index: int):
        """What a write of object ``index`` does: ``writer(sub, value)`` checks it (raises
        ``SdoAbortedError``) and acts on it. Objects without a meaning here only store."""
        return self._writers.get(index, _store_only)

    def write_object(self, index: int, sub: int, value) -> None:
        """An SDO download, before the SDO server stores the value."""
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

    def _write_cycle_period(self, sub: int, value: int) -> None:
        self._sync_period(value)

    def on_nmt_change(self, old: int, new: int) -> None:
        """0x6007: what losing the master's connection does while enabled (CiA 402)."""
        if old != OPERATIONAL or self.sm.state is not State.OPERATION_ENABLED:
            return
        option = self.value(0x6007)
        if option == 1:
            self.fault(EMCY_COMMUNICATION, "NMT left OPERATIONAL while enabled (0x6007 = 1)")
        elif option == 2:
            self.controlword(0x00)   # disable voltage
        elif option == 3:
            self.controlword(0x02)   # quick stop


def _store_only(sub: int, value) -> None:
    """An object the drive gives no meaning of its own: the stored value is all it is."""
