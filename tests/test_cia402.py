"""The CiA 402 state machine: every transition, statusword patterns, master sequence."""

from __future__ import annotations

import pytest

from hil.canopen import cia402
from hil.canopen.cia402 import (DISABLE_OPERATION, DISABLE_VOLTAGE, ENABLE_OPERATION, FAULT_RESET,
                        POWER_UP, QUICK_STOP, SHUTDOWN, SWITCH_ON, Command, Cia402,
                        State, command_from_controlword,
                        next_controlword_towards_operation_enabled, state_from_statusword)

S = State

# How to reach each state from power-up: drive events (str) and controlwords (int).
PATHS: dict[State, list] = {
    S.NOT_READY_TO_SWITCH_ON: [],
    S.SWITCH_ON_DISABLED: ["power_on"],
    S.READY_TO_SWITCH_ON: ["power_on", SHUTDOWN],
    S.SWITCHED_ON: ["power_on", SHUTDOWN, SWITCH_ON],
    S.OPERATION_ENABLED: ["power_on", SHUTDOWN, SWITCH_ON, ENABLE_OPERATION],
    S.QUICK_STOP_ACTIVE: ["power_on", SHUTDOWN, SWITCH_ON, ENABLE_OPERATION, QUICK_STOP],
    S.FAULT_REACTION_ACTIVE: ["power_on", "fault"],
    S.FAULT: ["power_on", "fault", "fault_reaction_done"],
}


def _do(drive: Cia402, step) -> list[cia402.Transition]:
    if isinstance(step, int):
        return drive.apply_controlword(step)
    if step == "fault":
        return drive.fault("test fault")
    return getattr(drive, step)()


def drive_in(state: State) -> Cia402:
    drive = Cia402(powered=False)
    for step in PATHS[state]:
        _do(drive, step)
    assert drive.state is state
    return drive


# (start state, controlword or event, end state, transition numbers taken)
TRANSITIONS = [
    (S.NOT_READY_TO_SWITCH_ON, "power_on", S.SWITCH_ON_DISABLED, [1]),
    (S.SWITCH_ON_DISABLED, SHUTDOWN, S.READY_TO_SWITCH_ON, [2]),
    (S.READY_TO_SWITCH_ON, SWITCH_ON, S.SWITCHED_ON, [3]),
    (S.READY_TO_SWITCH_ON, ENABLE_OPERATION, S.OPERATION_ENABLED, [3, 4]),
    (S.SWITCHED_ON, ENABLE_OPERATION, S.OPERATION_ENABLED, [4]),
    (S.OPERATION_ENABLED, DISABLE_OPERATION, S.SWITCHED_ON, [5]),
    (S.SWITCHED_ON, SHUTDOWN, S.READY_TO_SWITCH_ON, [6]),
    (S.READY_TO_SWITCH_ON, DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED, [7]),
    (S.READY_TO_SWITCH_ON, QUICK_STOP, S.SWITCH_ON_DISABLED, [7]),
    (S.OPERATION_ENABLED, SHUTDOWN, S.READY_TO_SWITCH_ON, [8]),
    (S.OPERATION_ENABLED, DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED, [9]),
    (S.SWITCHED_ON, DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED, [10]),
    (S.SWITCHED_ON, QUICK_STOP, S.SWITCH_ON_DISABLED, [10]),
    (S.OPERATION_ENABLED, QUICK_STOP, S.QUICK_STOP_ACTIVE, [11]),
    (S.QUICK_STOP_ACTIVE, DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED, [12]),
    *[(s, "fault", S.FAULT_REACTION_ACTIVE, [13])
      for s in S if s not in (S.FAULT, S.FAULT_REACTION_ACTIVE)],
    (S.FAULT_REACTION_ACTIVE, "fault_reaction_done", S.FAULT, [14]),
    (S.FAULT, FAULT_RESET, S.SWITCH_ON_DISABLED, [15]),
    (S.QUICK_STOP_ACTIVE, ENABLE_OPERATION, S.OPERATION_ENABLED, [16]),
    # "don't care" bits of the command table
    (S.SWITCH_ON_DISABLED, 0x0E, S.READY_TO_SWITCH_ON, [2]),       # Shutdown, bit 3 set
    (S.OPERATION_ENABLED, 0x0D, S.SWITCH_ON_DISABLED, [9]),        # bit 1 clear
    (S.OPERATION_ENABLED, 0x0B, S.QUICK_STOP_ACTIVE, [11]),        # bit 2 clear
    (S.SWITCHED_ON, 0x7F, S.OPERATION_ENABLED, [4]),               # bits 4..6 ignored
    (S.FAULT, 0x8F, S.SWITCH_ON_DISABLED, [15]),                   # bits 0..3 any
]


@pytest.mark.parametrize("start, step, end, numbers", TRANSITIONS,
                         ids=[f"{t[0].name}-{t[1]}-{t[3]}" for t in TRANSITIONS])
def test_transition(start, step, end, numbers):
    drive = drive_in(start)
    taken = _do(drive, step)
    assert drive.state is end
    assert [t.number for t in taken] == numbers
    assert taken[0].source is start and taken[-1].target is end
    for a, b in zip(taken, taken[1:]):
        assert a.target is b.source


def test_transitions_0_to_16_all_covered():
    covered = {n for *_, numbers in TRANSITIONS for n in numbers} | {POWER_UP.number}
    assert covered == set(range(17))


def test_transitions_0_and_1_on_construction():
    assert POWER_UP == cia402.Transition(0, None, S.NOT_READY_TO_SWITCH_ON)
    assert str(POWER_UP) == "0: START -> NOT_READY_TO_SWITCH_ON"
    unpowered = Cia402(powered=False)
    assert unpowered.state is S.NOT_READY_TO_SWITCH_ON
    assert unpowered.start_transitions == [POWER_UP]
    drive = Cia402()
    assert drive.state is S.SWITCH_ON_DISABLED
    assert [str(t) for t in drive.start_transitions] == [
        "0: START -> NOT_READY_TO_SWITCH_ON", "1: NOT_READY_TO_SWITCH_ON -> SWITCH_ON_DISABLED"]
    assert drive.power_on() == []


VALID = {(start, step) for start, step, *_ in TRANSITIONS}
STEPS = [SHUTDOWN, SWITCH_ON, ENABLE_OPERATION, DISABLE_VOLTAGE, QUICK_STOP, FAULT_RESET,
         "power_on", "fault_reaction_done"]


@pytest.mark.parametrize("start", list(S), ids=lambda s: s.name)
def test_invalid_commands_change_nothing(start):
    for step in STEPS:
        if (start, step) in VALID:
            continue
        drive = drive_in(start)
        before = drive.statusword
        assert _do(drive, step) == [], (start, step)
        assert drive.state is start and drive.statusword == before


@pytest.mark.parametrize("start", [S.FAULT_REACTION_ACTIVE, S.FAULT], ids=lambda s: s.name)
def test_fault_while_faulted_changes_nothing(start):
    drive = drive_in(start)
    assert drive.fault("again") == [] and drive.state is start
    assert drive.fault_reason == "test fault"


def test_fault_reset_needs_a_rising_edge():
    drive = drive_in(S.FAULT_REACTION_ACTIVE)
    assert drive.apply_controlword(FAULT_RESET) == []        # too early: not in FAULT yet
    drive.fault_reaction_done()
    assert drive.apply_controlword(FAULT_RESET) == []        # bit 7 still high: no edge
    assert drive.state is S.FAULT
    assert drive.apply_controlword(DISABLE_VOLTAGE) == []
    assert [t.number for t in drive.apply_controlword(FAULT_RESET)] == [15]
    assert drive.state is S.SWITCH_ON_DISABLED and drive.fault_reason is None


def test_bit7_outside_fault_is_fault_reset_only():
    drive = drive_in(S.OPERATION_ENABLED)
    assert command_from_controlword(0x80) is Command.FAULT_RESET
    assert drive.apply_controlword(0x80) == [] and drive.state is S.OPERATION_ENABLED


@pytest.mark.parametrize("cw, command", [
    (0x06, Command.SHUTDOWN), (0x0E, Command.SHUTDOWN), (0x07, Command.SWITCH_ON),
    (0x0F, Command.ENABLE_OPERATION), (0x00, Command.DISABLE_VOLTAGE),
    (0x05, Command.DISABLE_VOLTAGE), (0x02, Command.QUICK_STOP), (0x0B, Command.QUICK_STOP),
    (0x80, Command.FAULT_RESET), (0x86, Command.FAULT_RESET)])
def test_command_coding(cw, command):
    assert command_from_controlword(cw) is command


@pytest.mark.parametrize("cw", [-1, 0x10000, 1.0, None])
def test_controlword_must_be_a_16_bit_integer(cw):
    with pytest.raises(ValueError, match="controlword"):
        command_from_controlword(cw)


EXPECTED_STATUSWORD = {   # bits 0..6 and bit 9 (remote), no warning/target/limit flags
    S.NOT_READY_TO_SWITCH_ON: 0x0220,
    S.SWITCH_ON_DISABLED: 0x0260,
    S.READY_TO_SWITCH_ON: 0x0231,
    S.SWITCHED_ON: 0x0233,
    S.OPERATION_ENABLED: 0x0237,
    S.QUICK_STOP_ACTIVE: 0x0217,
    S.FAULT_REACTION_ACTIVE: 0x023F,
    S.FAULT: 0x0228,
}


@pytest.mark.parametrize("state", list(S), ids=lambda s: s.name)
def test_statusword_round_trips(state):
    drive = drive_in(state)
    sw = drive.statusword
    assert sw == EXPECTED_STATUSWORD[state]
    assert state_from_statusword(sw) is state
    assert sw & cia402.SW_REMOTE
    assert bool(sw & cia402.SW_FAULT) == (state in (S.FAULT, S.FAULT_REACTION_ACTIVE))
    assert bool(sw & cia402.SW_QUICK_STOP) == (state is not S.QUICK_STOP_ACTIVE)
    drive.warning = drive.target_reached = drive.internal_limit_active = True
    flagged = drive.statusword
    assert flagged == sw | 0x0080 | 0x0400 | 0x0800
    assert state_from_statusword(flagged) is state


def test_state_from_statusword_uses_the_standard_masks():
    assert state_from_statusword(0x0040) is S.SWITCH_ON_DISABLED
    assert state_from_statusword(0xFF70) is S.SWITCH_ON_DISABLED   # 0x4F mask
    assert state_from_statusword(0x0021) is S.READY_TO_SWITCH_ON
    assert state_from_statusword(0x0007) is S.QUICK_STOP_ACTIVE
    assert state_from_statusword(0x0027) is S.OPERATION_ENABLED
    with pytest.raises(ValueError, match="0x0001"):
        state_from_statusword(0x0001)    # bit 5 and 6 clear, ready: no state


@pytest.mark.parametrize("state", list(S), ids=lambda s: s.name)
def test_force_enabled_only_in_operation_enabled(state):
    assert drive_in(state).force_enabled == (state is S.OPERATION_ENABLED)


@pytest.mark.parametrize("previous", [0x00, FAULT_RESET], ids=["prev-0x00", "prev-0x80"])
@pytest.mark.parametrize("state", list(S), ids=lambda s: s.name)
def test_master_sequence_reaches_operation_enabled(state, previous):
    """The master sends one controlword per cycle; the drive's own transitions (1, 14) happen
    after the first one, as they would while the master waits."""
    drive = drive_in(state)
    drive._previous_controlword = previous       # what the master sent last
    sent = 0
    while drive.state is not S.OPERATION_ENABLED:
        assert sent < 4, f"{state.name}: not enabled after 4 controlwords"
        cw = next_controlword_towards_operation_enabled(drive.state, previous)
        drive.apply_controlword(cw)
        previous, sent = cw, sent + 1
        drive.power_on()
        drive.fault_reaction_done()
    assert next_controlword_towards_operation_enabled(S.OPERATION_ENABLED) == ENABLE_OPERATION


def test_master_controlword_values():
    assert (SHUTDOWN, SWITCH_ON, ENABLE_OPERATION, DISABLE_VOLTAGE, QUICK_STOP,
            DISABLE_OPERATION, FAULT_RESET) == (0x06, 0x07, 0x0F, 0x00, 0x02, 0x07, 0x80)


def test_a_repeated_controlword_acts_as_if_applied_in_full():
    """The drive applies the RPDO's controlword at every SYNC; a repeat of one that changed
    nothing returns at once. Random sequences of controlwords and faults give the same states
    and transitions as a machine that always evaluates in full."""
    import random

    words = [SHUTDOWN, SWITCH_ON, ENABLE_OPERATION, DISABLE_OPERATION, DISABLE_VOLTAGE,
             QUICK_STOP, FAULT_RESET, 0x0000, 0x0007 | 0x0080]
    rng = random.Random(7)
    for _ in range(200):
        fast, full = Cia402(), Cia402()
        for _ in range(60):
            if rng.random() < 0.05:
                assert fast.fault("test") == full.fault("test")
                assert fast.fault_reaction_done() == full.fault_reaction_done()
                continue
            cw = rng.choice(words) if rng.random() < 0.3 else fast._previous_controlword
            full._unmoved = None  # never the shortcut
            assert fast.apply_controlword(cw) == full.apply_controlword(cw)
            assert fast.state is full.state and fast.statusword == full.statusword
