"""The controller node against a scripted plant on a fake bus and a fake clock
(``scripted_plant``): its bring-up, a late and a missing TPDO, its stop sequence and the
phases of its life. No process, no network namespace, no FMU; each run takes a fraction of a
second and is the same every time."""

import math
from dataclasses import replace
from pathlib import Path

import pytest

from fakebus import RowCollector
from hil.canopen.network import load_network
from hil.config.faults import Drop
from hil.config.scenario import load_scenario
from hil.control.cycles import LOCKSTEP_LOST_S
from hil.control.node import STOP_CYCLES, ControllerNode
from hil.control.state import TRANSITIONS, Phase, PhaseLog
from hil.cycle import FakeClock
from hil.errors import NodeError
from scripted_plant import (DISABLE, ENABLE, QUICK_STOP, SHUTDOWN, ScriptedBus,
                            ScriptedPlant)

ROOT = Path(__file__).resolve().parents[1]
ENABLE_SYNCS = 4  # the scripted drive: SOD, RTSO, SO, OE: time zero is the 4th SYNC
K = 5  # the cycle a test spoils


class SpyLaw:
    """The scenario's own law, with what it was given: ("step", x_m, phi) or ("hold", n)."""

    def __init__(self, law):
        self._law, self.calls, self.on_step = law, [], None

    def step(self, x_m, phi, *ref):
        self.calls.append(("step", x_m, phi))
        if self.on_step is not None:
            self.on_step(sum(c[0] == "step" for c in self.calls))
        return self._law.step(x_m, phi, *ref)

    def hold(self, periods=1):
        self.calls.append(("hold", periods))
        self._law.hold(periods)

    def __getattr__(self, name):
        return getattr(self._law, name)


@pytest.fixture
def bench():
    """``run(mode, script=..., faults=..., on_step=...)`` -> (node, report, plant, bus, rows)."""
    made = []

    def run(mode="lockstep", script=lambda plant: None, faults=(), on_step=None,
            duration_s=0.02, network=None):
        from controller import make_law
        sc = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
        sc = replace(sc, run=replace(sc.run, duration_s=duration_s), faults=tuple(faults))
        clock = FakeClock(100.0)
        plant = ScriptedPlant(clock)
        bus = ScriptedBus(plant, clock)
        made.append(bus)
        script(plant)
        rows = RowCollector()
        law = SpyLaw(make_law(sc.controller))
        node = ControllerNode(sc, network or load_network(sc.network), bus, mode, clock=clock,
                              law=law, recorder=rows)
        if on_step is not None:
            law.on_step = lambda n: on_step(node, n)
        rep = node.run()
        return node, rep, plant, bus, rows

    yield run
    for bus in made:
        bus.shutdown()


def column(node, rows, name):
    i = node.schema.columns.index(name)
    return [r[i] for r in rows.rows]


# -- bring-up ----------------------------------------------------------------------------------
def test_bring_up_resets_configures_starts_then_enables_and_time_zero_is_operation_enabled(bench):
    node, rep, plant, bus, rows = bench()
    assert (rep.outcome, rep.cycles) == ("completed", 20)
    ids = [m.arbitration_id for m in bus.sent]
    # NMT reset communication to all first, then SDO only, then NMT start to each node ...
    assert bytes(bus.sent[0].data) == bytes((0x82, 0)) and ids[0] == 0x000
    first_start = next(i for i, m in enumerate(bus.sent) if bytes(m.data) == b"\x01\x01")
    assert {i for i in ids[1:first_start]} == {0x601, 0x602}
    assert [bytes(m.data) for m in bus.sent[first_start:first_start + 2]] == [b"\x01\x01",
                                                                              b"\x01\x02"]
    # ... before the first SYNC: the start-up is done while no SYNC runs
    assert ids.index(0x080) == first_start + 2
    # CiA 402 enable: Shutdown, then Switch on + Enable operation until OPERATION ENABLED
    cws = [cw for cw, _ in plant.rpdos]
    assert cws[:ENABLE_SYNCS - 1] == [SHUTDOWN, ENABLE, ENABLE]
    assert rep.enable_cycles == ENABLE_SYNCS
    # time zero is the SYNC that found the drive enabled: its values are cycle 0's
    assert column(node, rows, "seq")[:3] == [0, 1, 2]
    m_per_inc = node.link.m_per_inc
    assert column(node, rows, "x_meas")[0] == plant.position(ENABLE_SYNCS) * m_per_inc
    assert column(node, rows, "statusword")[0] == 0x0237
    assert node.phases.path == [Phase.IDLE, Phase.BRINGING_UP, Phase.ENABLING, Phase.RUNNING,
                                Phase.STOPPING, Phase.ENDED]


def test_time_zero_is_the_drives_first_sync_enabled_even_when_its_answer_came_late(bench):
    """Real time: the drive's TPDO of the SYNC at which it is first enabled comes 0.86 periods
    after it, past the cycles' receive deadline (0.6) but before the next tick (a drive busy
    with its own enable did so): that SYNC is still the master's time zero, as it is the
    drive's, and its counter is recorded. (Before, the master took the next SYNC, and each of
    its cycles was paired with the drive's row of the slot before.)"""
    sc_period = 0.001
    node, rep, plant, bus, rows = bench(
        "realtime", script=lambda p: p.late.update({(ENABLE_SYNCS, "drive"): 0.86 * sc_period}))
    assert node.sc.controller.period_s == sc_period and rep.outcome == "completed"
    assert rep.enable_cycles == ENABLE_SYNCS
    assert rep.zero_sync_counter == ENABLE_SYNCS  # the SYNC counter runs 1, 2, ... from tick 0
    assert column(node, rows, "x_meas")[0] == plant.position(ENABLE_SYNCS) * node.link.m_per_inc
    assert column(node, rows, "missing")[:3] == [0, 0, 0]


def test_a_drive_whose_mode_is_not_cst_fails_the_bring_up_before_any_sync(bench):
    def script(plant):
        plant.aborts[(1, 0x6060, 0)] = 0x06090030  # value range exceeded
    with pytest.raises(NodeError, match=r"drive \(node 1\) 0x6060:0: SDO write aborted: "
                                        r"Code 0x06090030"):
        bench(script=script)


def test_a_drive_that_never_enables_ends_the_bring_up_at_the_network_files_enable_time(bench):
    """``master.enable_time`` (ms, the bench's extension of the network file) bounds the CiA 402
    enable, and the error says where the limit came from."""
    net = load_network()
    net = replace(net, master=replace(net.master, enable_time=30))
    object.__setattr__(net, "source", load_network().source)

    def script(plant):
        step = plant._sync

        def ignoring_every_controlword():
            plant.controlword = 0x0000  # Disable voltage, whatever the master sent
            return step()
        plant._sync = ignoring_every_controlword
    with pytest.raises(NodeError, match=r"did not reach OPERATION_ENABLED within 30 ms of SYNCs "
                                        r"\(master.enable_time of the network file; last "
                                        r"state: SWITCH_ON_DISABLED\)"):
        bench("realtime", script=script, network=net)


def test_a_stop_requested_before_the_start_up_sends_nothing():
    sc = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    clock = FakeClock()
    bus = ScriptedBus(ScriptedPlant(clock), clock)
    node = ControllerNode(sc, load_network(sc.network), bus, "lockstep", clock=clock)
    node.stop_requested.set()
    rep = node.run()
    bus.shutdown()
    assert (rep.outcome, bus.sent) == ("interrupted", [])
    assert node.phases.path == [Phase.IDLE, Phase.ENDED] and not node.started


# -- a missing and a late TPDO -------------------------------------------------------------
@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_a_missing_tpdo_is_counted_and_the_law_holds_its_last_command(bench, mode):
    """Real time: missing at the receive deadline; lockstep (with a frame fault in the
    scenario): after ``master.lockstep_rx_timeout_s``."""
    node, rep, plant, bus, rows = bench(
        mode, script=lambda p: p.dropped.add((ENABLE_SYNCS + K, "encoder")),
        faults=(Drop(),) if mode == "lockstep" else ())
    assert rep.outcome == "completed" and rep.cycles == 20
    assert (rep.missing_tpdos, rep.stale_frames, rep.late_tpdos) == (1, 0, 0)
    missing, force = column(node, rows, "missing"), column(node, rows, "force_cmd")
    assert missing[K] == 1 and sum(missing) == 1
    assert force[K] == force[K - 1]  # the last command again
    assert math.isnan(column(node, rows, "sigma")[K])
    assert math.isnan(column(node, rows, "rtt_us")[K])
    calls = node.law.calls
    assert calls[K] == ("hold", 1) and [c[0] for c in calls].count("hold") == 1
    assert len(calls) == 20  # one step or hold a cycle
    assert [e[3] for e in rep.events if e[2] == "missing"] == \
        [f"SYNC {K}: 1 TPDO(s) not received in time"]


def test_a_stall_in_the_last_cycle_skips_only_the_ticks_of_the_scenario(bench):
    """The machine stalls the controller 3.5 periods in its next-to-last cycle: the last
    cycle's tick is skipped (counted), the ticks past the scenario's end are no cycles."""
    def stall(node, n):
        if n == 19:  # the law's step of cycle 18 of 20
            node.clock.advance(3.5e-3)

    node, rep, plant, bus, rows = bench("realtime", on_step=stall)
    assert rep.cycles == 19 and rep.skipped_ticks == 1
    assert rep.cycles + rep.skipped_ticks == node.sc.n_cycles


def test_real_time_sends_each_cycles_sync_from_the_timer_and_records_when_it_went(bench):
    """Real time: each cycle's SYNC goes from inside the timer at its tick, made before it
    (``sync_sent_us``: how late it was handed to the bus; 0 on a fake clock that wakes on
    time). The plant gets as many SYNCs as in lockstep (which sends each after its tick and
    records no ``sync_sent_us``): none past the last cycle."""
    node, rep, plant, bus, rows = bench("realtime")
    sent = column(node, rows, "sync_sent_us")
    assert rep.cycles == node.sc.n_cycles == 20
    assert math.isnan(sent[0]) and sent[1:] == [0.0] * 19  # cycle 0: the enable's SYNC
    syncs = plant.syncs
    node, rep, plant, bus, rows = bench("lockstep")
    assert all(math.isnan(v) for v in column(node, rows, "sync_sent_us"))
    assert rep.cycles == 20 and plant.syncs == syncs


def test_a_late_tpdo_is_stale_and_never_taken_for_the_next_cycles(bench):
    """Real time: the drive's TPDO of cycle K comes in cycle K + 1, received before that
    cycle's SYNC was sent: missing in K, stale and late in K + 1, where the law steps on the
    fresh TPDO's position, not the late one's."""
    node, rep, plant, bus, rows = bench(
        "realtime", script=lambda p: p.held.add((ENABLE_SYNCS + K, "drive")))
    assert (rep.missing_tpdos, rep.stale_frames, rep.late_tpdos) == (1, 1, 1)
    assert column(node, rows, "missing")[K:K + 2] == [1, 0]
    assert column(node, rows, "stale")[K:K + 2] == [0, 1]
    m = node.link.m_per_inc
    assert node.law.calls[K] == ("hold", 1)
    assert node.law.calls[K + 1][1] == plant.position(ENABLE_SYNCS + K + 1) * m
    assert column(node, rows, "x_meas")[K + 1] == plant.position(ENABLE_SYNCS + K + 1) * m


def test_lockstep_without_frame_faults_ends_node_lost_when_the_plant_falls_silent(bench):
    def script(plant):
        plant.dropped.update((n, w) for n in range(ENABLE_SYNCS + K, 200)
                             for w in ("drive", "encoder"))
    node, rep, plant, bus, rows = bench(script=script)
    assert rep.outcome == "node_lost" and "no TPDO from the plant for 1.0 s" in rep.reason
    assert rep.cycles == K and rep.missing_tpdos == 0
    assert node.clock.now() >= 100.0 + LOCKSTEP_LOST_S
    # the stop sequence is tried (a Quick stop RPDO), not confirmed: the node_lost of its first
    # exchange ends it there, before its NMT pre-operational (as the code stands)
    assert plant.rpdos[-1] == (QUICK_STOP, 0)
    assert any(e[2] == "stop" and "not confirmed" in e[3] for e in rep.events)
    assert (0x80, 0) not in plant.nmt_log
    assert node.phases.path[-2:] == [Phase.STOPPING, Phase.ENDED]


# -- the stop sequence --------------------------------------------------------------------------
def test_the_stop_is_quick_stop_then_disable_voltage_then_pre_operational(bench):
    node, rep, plant, bus, rows = bench()
    tail = [cw for cw, _ in plant.rpdos[-2:]]
    assert tail == [QUICK_STOP, DISABLE] and plant.rpdos[-1][1] == 0
    assert plant.state == "SOD" and plant.nmt_log[-1] == (0x80, 0)
    assert [e[3] for e in rep.events if e[2] == "state"][-2:] == [
        "stop: drive reports QUICK_STOP_ACTIVE", "stop: drive reports SWITCH_ON_DISABLED"]
    assert (rep.outcome, rep.reason) == ("completed", "")


def test_a_drive_that_ignores_quick_stop_is_given_stop_cycles_syncs_then_disabled(bench):
    def script(plant):
        answer = plant.answer

        def ignoring_quick_stop(msg):
            out = answer(msg)
            if plant.controlword == QUICK_STOP:
                plant.controlword = ENABLE
            return out
        plant.answer = ignoring_quick_stop
    node, rep, plant, bus, rows = bench(script=script)
    assert [cw for cw, _ in plant.rpdos].count(QUICK_STOP) == STOP_CYCLES
    assert any(e[3] == "drive did not confirm QUICK_STOP_ACTIVE" for e in rep.events)
    assert plant.rpdos[-1][0] == DISABLE and plant.state == "SOD"


def test_a_stop_requested_mid_run_ends_interrupted_after_the_stop_sequence(bench):
    def on_step(node, n):
        if n == 7:
            node.stop_requested.set()
    node, rep, plant, bus, rows = bench(on_step=on_step)
    assert (rep.outcome, rep.reason) == ("interrupted", "stopped by a signal")
    assert rep.cycles == 7 and len(rows.rows) == 7
    assert [cw for cw, _ in plant.rpdos[-2:]] == [QUICK_STOP, DISABLE]
    assert any(e[2] == "stop" and e[3] == "stop requested at t = 0.007 s" for e in rep.events)


# -- the phases ---------------------------------------------------------------------------------
def test_every_phase_has_its_transitions_and_ended_is_the_only_end():
    assert set(TRANSITIONS) == set(Phase)
    assert [p for p, nxt in TRANSITIONS.items() if not nxt] == [Phase.ENDED]
    assert all(Phase.ENDED in nxt for p, nxt in TRANSITIONS.items() if p is not Phase.ENDED)


def test_a_phase_that_may_not_follow_is_refused_and_named():
    log = PhaseLog()
    with pytest.raises(NodeError, match="phase RUNNING cannot follow IDLE"):
        log.enter(Phase.RUNNING)
    for p in (Phase.BRINGING_UP, Phase.ENABLING, Phase.RUNNING):
        log.enter(p)
    assert log.started and log.now is Phase.RUNNING
    with pytest.raises(NodeError, match="phase ENABLING cannot follow RUNNING"):
        log.enter(Phase.ENABLING)


def test_the_supervisors_usual_cycle_still_sees_a_fault_and_a_recovery():
    """Its fast path (drive heard, enabled as last cycle, not down) ends at the first cycle
    that differs: a new statusword, a missing TPDO, the recovery cycle."""
    from hil.control.supervisor import Supervisor
    events = []
    sup = Supervisor("recover", 3, 1e-3, lambda k, t: events.append(k))
    enabled, fault = 0x0237, 0x0218
    assert [sup.cycle(k, True, enabled) for k in range(3)] == [None] * 3
    assert sup.cycle(3, True, fault) is not None and events == ["drive_fault"]
    assert sup.cycle(4, True, enabled) is None and sup.resumed and sup.recoveries == 1
    assert sup.cycle(5, True, enabled) is None and not sup.resumed
    assert sup.cycle(6, False, enabled) is None and sup.silent == 1  # one missing: law holds
    assert [sup.cycle(k, False, enabled) for k in (7, 8)][-1] is not None  # 3 silent: down
    assert events == ["drive_fault", "recovered", "master_watchdog"]
