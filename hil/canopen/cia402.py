"""The CiA 402 (IEC 61800-7-201) drive state machine, pure: no I/O, no time.

Transitions (numbers as in the standard's state diagram):
   0 start -> NOT_READY_TO_SWITCH_ON          construction (``POWER_UP``)
   1 NOT_READY_TO_SWITCH_ON -> SWITCH_ON_DISABLED   initialisation done: by construction
                                               (default) or ``power_on()`` with powered=False
   2 SWITCH_ON_DISABLED -> READY_TO_SWITCH_ON  Shutdown
   3 READY_TO_SWITCH_ON -> SWITCHED_ON         Switch on (Switch on + enable: 3 then 4)
   4 SWITCHED_ON -> OPERATION_ENABLED          Enable operation
   5 OPERATION_ENABLED -> SWITCHED_ON          Disable operation
   6 SWITCHED_ON -> READY_TO_SWITCH_ON         Shutdown
   7 READY_TO_SWITCH_ON -> SWITCH_ON_DISABLED  Disable voltage or Quick stop
   8 OPERATION_ENABLED -> READY_TO_SWITCH_ON   Shutdown
   9 OPERATION_ENABLED -> SWITCH_ON_DISABLED   Disable voltage
  10 SWITCHED_ON -> SWITCH_ON_DISABLED         Disable voltage or Quick stop
  11 OPERATION_ENABLED -> QUICK_STOP_ACTIVE    Quick stop
  12 QUICK_STOP_ACTIVE -> SWITCH_ON_DISABLED   Disable voltage
  13 any but FAULT(_REACTION_ACTIVE) -> FAULT_REACTION_ACTIVE   ``fault(reason)``
  14 FAULT_REACTION_ACTIVE -> FAULT            ``fault_reaction_done()``
  15 FAULT -> SWITCH_ON_DISABLED               Fault reset (rising edge of bit 7)
  16 QUICK_STOP_ACTIVE -> OPERATION_ENABLED    Enable operation

Controlword commands (bits 7, 3..0; x = any): Shutdown 0xxx_x110, Switch on 0xxx_0111
(= Disable operation), Switch on + enable operation / Enable operation 0xxx_1111, Disable
voltage 0xxx_xx0x, Quick stop 0xxx_x01x, Fault reset: bit 7 (bits 0..3 any). As in the
standard's command table, a controlword with bit 7 set is Fault reset only, whatever bits 0..3
say: outside FAULT it does nothing. Bits 4..6, 8 (mode specific, halt) are not interpreted.

Departures and choices: Quick stop stays in QUICK_STOP_ACTIVE until Disable voltage (12) or
Enable operation (16) (quick stop option code 5..8: no automatic 12); a fault reset always
succeeds (a drive whose fault persists calls ``fault`` again); ``fault`` in
FAULT_REACTION_ACTIVE or FAULT changes nothing.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class State(enum.Enum):
    NOT_READY_TO_SWITCH_ON = "not ready to switch on"
    SWITCH_ON_DISABLED = "switch on disabled"
    READY_TO_SWITCH_ON = "ready to switch on"
    SWITCHED_ON = "switched on"
    OPERATION_ENABLED = "operation enabled"
    QUICK_STOP_ACTIVE = "quick stop active"
    FAULT_REACTION_ACTIVE = "fault reaction active"
    FAULT = "fault"


# the states Disable voltage switches off (transitions 7, 9, 10, 12 to SWITCH ON DISABLED)
SWITCHED_ON_STATES = (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED,
                      State.QUICK_STOP_ACTIVE)


class Command(enum.Enum):
    """What a controlword asks for (bits 7 and 0..3)."""

    SHUTDOWN = "shutdown"
    SWITCH_ON = "switch on / disable operation"
    ENABLE_OPERATION = "switch on + enable operation / enable operation"
    DISABLE_VOLTAGE = "disable voltage"
    QUICK_STOP = "quick stop"
    FAULT_RESET = "fault reset"


@dataclass(frozen=True)
class Transition:
    number: int
    source: State | None      # None for transition 0 (start)
    target: State

    def __str__(self) -> str:
        start = self.source.name if self.source else "START"
        return f"{self.number}: {start} -> {self.target.name}"


S = State
POWER_UP = Transition(0, None, S.NOT_READY_TO_SWITCH_ON)

# --- controlword values a master sends ---
# Modes of operation (0x6060/0x6061) and their bit in supported drive modes (0x6502).
MODE_CST = 10   # cyclic synchronous torque
MODE_BITS = {1: 0, 2: 1, 3: 2, 4: 3, 6: 5, 7: 6, 8: 7, 9: 8, 10: 9}

SHUTDOWN = 0x06
SWITCH_ON = 0x07
ENABLE_OPERATION = 0x0F
DISABLE_VOLTAGE = 0x00
QUICK_STOP = 0x02
DISABLE_OPERATION = 0x07
FAULT_RESET = 0x80

_FAULT_RESET_BIT = 0x80

# --- statusword bits ---
SW_READY_TO_SWITCH_ON = 1 << 0
SW_SWITCHED_ON = 1 << 1
SW_OPERATION_ENABLED = 1 << 2
SW_FAULT = 1 << 3
SW_VOLTAGE_ENABLED = 1 << 4
SW_QUICK_STOP = 1 << 5          # 1 = not in quick stop
SW_SWITCH_ON_DISABLED = 1 << 6
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_INTERNAL_LIMIT_ACTIVE = 1 << 11
# Bit 12 is the mode's: in the cyclic synchronous modes (CSP, CSV, CST) "target value
# ignored" (0) or "drive follows the command value" (1), set while OPERATION ENABLED.
SW_DRIVE_FOLLOWS = 1 << 12

# (mask, value) of bits 0..3, 5, 6 per state, as in the standard's statusword table.
STATUSWORD_PATTERNS: dict[State, tuple[int, int]] = {
    S.NOT_READY_TO_SWITCH_ON: (0x4F, 0x00),
    S.SWITCH_ON_DISABLED: (0x4F, 0x40),
    S.READY_TO_SWITCH_ON: (0x6F, 0x21),
    S.SWITCHED_ON: (0x6F, 0x23),
    S.OPERATION_ENABLED: (0x6F, 0x27),
    S.QUICK_STOP_ACTIVE: (0x6F, 0x07),
    S.FAULT_REACTION_ACTIVE: (0x4F, 0x0F),
    S.FAULT: (0x4F, 0x08),
}

# Voltage enabled (bit 4): the power stage is (or may be) energised.
_VOLTAGE_STATES = frozenset({S.READY_TO_SWITCH_ON, S.SWITCHED_ON, S.OPERATION_ENABLED,
                             S.QUICK_STOP_ACTIVE, S.FAULT_REACTION_ACTIVE})

# (state, command) -> the transitions taken; anything absent is an invalid command: no change.
_TABLE: dict[tuple[State, Command], tuple[tuple[int, State], ...]] = {
    (S.SWITCH_ON_DISABLED, Command.SHUTDOWN): ((2, S.READY_TO_SWITCH_ON),),
    (S.READY_TO_SWITCH_ON, Command.SWITCH_ON): ((3, S.SWITCHED_ON),),
    (S.READY_TO_SWITCH_ON, Command.ENABLE_OPERATION): ((3, S.SWITCHED_ON),
                                                      (4, S.OPERATION_ENABLED)),
    (S.SWITCHED_ON, Command.ENABLE_OPERATION): ((4, S.OPERATION_ENABLED),),
    (S.OPERATION_ENABLED, Command.SWITCH_ON): ((5, S.SWITCHED_ON),),
    (S.SWITCHED_ON, Command.SHUTDOWN): ((6, S.READY_TO_SWITCH_ON),),
    (S.READY_TO_SWITCH_ON, Command.DISABLE_VOLTAGE): ((7, S.SWITCH_ON_DISABLED),),
    (S.READY_TO_SWITCH_ON, Command.QUICK_STOP): ((7, S.SWITCH_ON_DISABLED),),
    (S.OPERATION_ENABLED, Command.SHUTDOWN): ((8, S.READY_TO_SWITCH_ON),),
    (S.OPERATION_ENABLED, Command.DISABLE_VOLTAGE): ((9, S.SWITCH_ON_DISABLED),),
    (S.SWITCHED_ON, Command.DISABLE_VOLTAGE): ((10, S.SWITCH_ON_DISABLED),),
    (S.SWITCHED_ON, Command.QUICK_STOP): ((10, S.SWITCH_ON_DISABLED),),
    (S.OPERATION_ENABLED, Command.QUICK_STOP): ((11, S.QUICK_STOP_ACTIVE),),
    (S.QUICK_STOP_ACTIVE, Command.DISABLE_VOLTAGE): ((12, S.SWITCH_ON_DISABLED),),
    (S.QUICK_STOP_ACTIVE, Command.ENABLE_OPERATION): ((16, S.OPERATION_ENABLED),),
}


def command_from_controlword(controlword: int) -> Command:
    """The command of a controlword (0..0xFFFF), decoded from bits 7 and 0..3."""
    if not isinstance(controlword, int) or not 0 <= controlword <= 0xFFFF:
        raise ValueError(f"controlword {controlword!r} is not an integer in 0..0xFFFF")
    if controlword & _FAULT_RESET_BIT:
        return Command.FAULT_RESET
    if not controlword & 0x02:
        return Command.DISABLE_VOLTAGE       # 0xxx_xx0x
    if not controlword & 0x04:
        return Command.QUICK_STOP            # 0xxx_x01x
    if not controlword & 0x01:
        return Command.SHUTDOWN              # 0xxx_x110
    if not controlword & 0x08:
        return Command.SWITCH_ON             # 0xxx_0111
    return Command.ENABLE_OPERATION          # 0xxx_1111


def state_from_statusword(statusword: int) -> State:
    """The drive state a master reads from a statusword (masks 0x4F / 0x6F)."""
    for state, (mask, value) in STATUSWORD_PATTERNS.items():
        if statusword & mask == value:
            return state
    raise ValueError(f"statusword 0x{statusword:04X} matches no CiA 402 state")


def next_controlword_towards_operation_enabled(state: State,
                                               previous_controlword: int = 0) -> int:
    """The controlword a master sends next to bring a drive in ``state`` to OPERATION_ENABLED.

    From FAULT that is Fault reset, which acts on a rising edge of bit 7: if the previous
    controlword already had bit 7 set, this returns DISABLE_VOLTAGE first to re-arm the edge.
    In NOT_READY_TO_SWITCH_ON and FAULT_REACTION_ACTIVE the drive moves on by itself (1, 14);
    the master sends DISABLE_VOLTAGE meanwhile, so the Fault reset that follows is an edge.
    At most 4 controlwords reach OPERATION_ENABLED from any state.
    """
    if state is S.FAULT:
        return DISABLE_VOLTAGE if previous_controlword & _FAULT_RESET_BIT else FAULT_RESET
    if state is S.SWITCH_ON_DISABLED:
        return SHUTDOWN
    if state in (S.READY_TO_SWITCH_ON, S.SWITCHED_ON, S.OPERATION_ENABLED,
                 S.QUICK_STOP_ACTIVE):
        return ENABLE_OPERATION           # 3+4, 4, stay, 16
    return DISABLE_VOLTAGE                # NOT_READY_TO_SWITCH_ON, FAULT_REACTION_ACTIVE


class Cia402:
    """The slave side: a CiA 402 state machine fed with controlwords and drive events.

    ``Cia402()`` is a drive that has initialised: it takes transitions 0 and 1 on
    construction and starts in SWITCH_ON_DISABLED (``start_transitions`` lists them, for the
    drive to record). ``Cia402(powered=False)`` stops after transition 0 in
    NOT_READY_TO_SWITCH_ON until ``power_on()`` takes transition 1. Every method that can
    change the state returns the transitions it took (empty when nothing changed).
    """

    def __init__(self, *, powered: bool = True) -> None:
        self._state = S.NOT_READY_TO_SWITCH_ON
        self._previous_controlword = 0
        self._unmoved: State | None = None  # the state the last controlword did not change
        self.fault_reason: str | None = None
        self.warning = False                 # statusword bit 7
        self.target_reached = False          # statusword bit 10
        self.internal_limit_active = False   # statusword bit 11
        self.start_transitions: list[Transition] = [POWER_UP]
        if powered:
            self.start_transitions += self.power_on()

    @property
    def state(self) -> State:
        return self._state

    @property
    def force_enabled(self) -> bool:
        """The drive may apply a force: only in OPERATION_ENABLED."""
        return self._state is S.OPERATION_ENABLED

    @property
    def statusword(self) -> int:
        sw = STATUSWORD_PATTERNS[self._state][1] | SW_REMOTE
        if self._state is not S.QUICK_STOP_ACTIVE:
            sw |= SW_QUICK_STOP
        if self._state in _VOLTAGE_STATES:
            sw |= SW_VOLTAGE_ENABLED
        if self.warning:
            sw |= SW_WARNING
        if self.target_reached:
            sw |= SW_TARGET_REACHED
        if self.internal_limit_active:
            sw |= SW_INTERNAL_LIMIT_ACTIVE
        return sw

    def _go(self, number: int, to: State) -> Transition:
        t = Transition(number, self._state, to)
        self._state = to
        return t

    def power_on(self) -> list[Transition]:
        """Initialisation done: NOT_READY_TO_SWITCH_ON -> SWITCH_ON_DISABLED (1)."""
        if self._state is not S.NOT_READY_TO_SWITCH_ON:
            return []
        return [self._go(1, S.SWITCH_ON_DISABLED)]

    def apply_controlword(self, controlword: int) -> list[Transition]:
        """Act on a controlword received from the master; invalid commands do nothing."""
        if controlword == self._previous_controlword and self._state is self._unmoved:
            return []  # (every cycle) the same as last time, which did nothing from this state
        command = command_from_controlword(controlword)
        rising_reset = bool(controlword & ~self._previous_controlword & _FAULT_RESET_BIT)
        self._previous_controlword = controlword
        if command is Command.FAULT_RESET:
            transitions = []
            if self._state is S.FAULT and rising_reset:
                self.fault_reason = None
                transitions.append(self._go(15, S.SWITCH_ON_DISABLED))
        else:
            transitions = [self._go(n, to) for n, to in _TABLE.get((self._state, command), ())]
        self._unmoved = None if transitions else self._state
        return transitions

    def fault(self, reason: str) -> list[Transition]:
        """A fault is detected: any state -> FAULT_REACTION_ACTIVE (13).

        Already in FAULT_REACTION_ACTIVE or FAULT: nothing changes (the first reason stays).
        """
        if self._state in (S.FAULT_REACTION_ACTIVE, S.FAULT):
            return []
        self.fault_reason = reason
        return [self._go(13, S.FAULT_REACTION_ACTIVE)]

    def fault_reaction_done(self) -> list[Transition]:
        """The fault reaction (e.g. braking) is complete: FAULT_REACTION_ACTIVE -> FAULT (14)."""
        if self._state is not S.FAULT_REACTION_ACTIVE:
            return []
        return [self._go(14, S.FAULT)]
