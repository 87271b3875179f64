"""The simulated servo drive as a CANopen device: CiA 402, cyclic synchronous torque, for a
linear axis (the "torque" objects carry force).

What the objects mean (``configs/canopen/crane_drive.eds``):

- 0x6040 controlword / 0x6041 statusword: the CiA 402 state machine (``cia402.py``), by RPDO
  or SDO;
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
- 0x2000 (manufacturer): the counter of the SYNC the TPDO answers, for stale detection.
"""

from __future__ import annotations

from canopen.sdo import SdoAbortedError

from hil.canopen.cia301 import (ABORT_VALUE_HIGH, ABORT_VALUE_LOW, ABORT_VALUE_RANGE,
                                EMCY_COMMUNICATION, EMCY_SYNC_LOST, ERROR_REGISTER_COMMUNICATION,
                                OPERATIONAL)
from hil.canopen.cia402 import MODE_BITS, MODE_CST, Cia402, State
from hil.canopen.slave import Slave



class ServoDrive(Slave):
    """The CiA 402 objects of the trolley drive; the node loop (``drive.py``) runs the
    physics and tells it ``position_m`` and ``applied_n``."""

    def __init__(self, *args, transitions=None, **kwargs):
        self._transitions = transitions or (lambda trs: None)
        super().__init__(*args, **kwargs)
        self.sm = Cia402()            # made again, with its transitions recorded, at boot
        self.target_permille = 0
        self.error_code = 0
        self.mode = self.value(0x6060)
        self.max_permille = self.value(0x6072)
        self.position_increments = 0.0  # 0x6064, set by the node at each SYNC
        self.torque_permille = 0.0      # 0x6077
        self.sync_counter = 0           # 0x2000

    def on_reset(self, application: bool) -> None:
        if application:
            self.sm = Cia402()
            self._transitions(self.sm.start_transitions)
            self.target_permille = 0
            self.error_code = 0
            self.mode = self.value(0x6060)
            self.max_permille = self.value(0x6072)

    @property
    def force_enabled(self) -> bool:
        return self.sm.force_enabled and self.mode == MODE_CST

    def set_mode(self, value: int) -> None:
        """0x6060: only the modes 0x6502 lists (and 0, no mode)."""
        if value != 0 and not (value in MODE_BITS
                               and self.value(0x6502) >> MODE_BITS[value] & 1):
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        self.mode = value

    def controlword(self, value: int) -> None:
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
                0x6071: lambda: self.target_permille, 0x603F: lambda: self.error_code,
                0x2000: lambda: self.sync_counter}.get(index, lambda: None)()

    def write_object(self, index: int, sub: int, value) -> None:
        if index == 0x6040:
            self.controlword(value)
        elif index == 0x6060:
            self.set_mode(value)
        elif index == 0x6071:
            self.target_permille = value
        elif index == 0x6007 and not 0 <= value <= 3:
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        elif index == 0x605A and not 5 <= value <= 8:
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        elif index == 0x6076 or (index in (0x608F, 0x6092) and sub in (1, 2)):
            if value == 0:  # a unit of zero
                raise SdoAbortedError(ABORT_VALUE_LOW)
        elif index == 0x6072:
            if value > 0x7FFF:
                raise SdoAbortedError(ABORT_VALUE_HIGH)
            self.max_permille = value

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
