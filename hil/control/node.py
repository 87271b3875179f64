"""The controller node: the plant's CANopen master, running the AFSMC (or SMC) law.

Start-up (``hil.canopen.master``): NMT reset communication, the boot-ups, the network file
applied by SDO (mode of operation, 0x1006, 0x1019, PDO mappings, heartbeats, the force limit
as 0x6072), the units read back, NMT start. Then everything runs on one tick grid t0 + i T
(real time) or as fast as the replies come (lockstep), one SYNC per tick:

1. enable: an RPDO with the next CiA 402 controlword (Shutdown, Switch on, Enable operation,
   a fault reset if needed) at each SYNC, until the drive's TPDO reports OPERATION ENABLED.
   That SYNC is time zero, cycle k = 0;
2. control, cycle k: send SYNC, read the TPDOs of this SYNC (drive: statusword, position;
   encoder: angle) — in real time only until ``master.rx_deadline_fraction`` of the period, in
   lockstep until ``master.lockstep_rx_timeout_s`` of wall time if the scenario has frame
   faults (else up to ``window.lost_s``, ``hil.control.timing``); a TPDO that has not come by
   then is missing —,
   run the law (on a missing sample: the last command again), send the RPDO;
3. stop, within one period of the last cycle: Quick stop, then Disable voltage (by RPDO, at
   SYNCs), then NMT pre-operational.

A stop request (``stop_requested``: SIGTERM, Ctrl-C) ends the cycles before the next one and
runs step 3; during the start-up, the drive is not enabled (outcome ``interrupted``).

Heartbeats and EMCYs of the nodes are consumed all along: a node whose heartbeat is overdue
ends the run with a ``NodeError``. The law itself is the pure ``controller`` package.

The node's life is a ``hil.control.state.Phase``: IDLE, BRINGING_UP (start-up), ENABLING (1.),
RUNNING (2., the cycles of ``hil.control.cycles``), STOPPING (3.), ENDED; the steps it may take
are ``hil.control.state.TRANSITIONS``, and ``node.phases.path`` is the way it went.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from controller import make_law
from hil.bus.rejected import count_rejected
from hil.bus.transport import frame_maker, frame_sender
from hil.canopen.cia301 import NMT_PRE_OPERATIONAL
from hil.canopen.cia402 import (DISABLE_VOLTAGE, MODE_CST, QUICK_STOP, State,
                                next_controlword_towards_operation_enabled,
                                state_from_statusword)
from hil.canopen.master import Master
from hil.canopen.network import Network
from hil.config.faults import FRAME_FAULTS, HOLDING_FAULTS
from hil.config.scenario import Scenario
from hil.control.applied import ForceWatch
from hil.control.cycles import ControlCycles
from hil.control.heartbeat import MasterHeartbeat
from hil.control.timing import (FALLBACK_WATCHDOG_CYCLES, lockstep_lost, master_watchdog_cycles,
                                verdict_cycles)
from hil.control.link import PlantLink, Watch
from hil.control.report import ControllerReport
from hil.control.state import Exchange, Phase, PhaseLog, Window
from hil.control.supervisor import Supervisor
from hil.cycle import CycleTimer, MonotonicClock, no_collection
from hil.errors import NodeError, StopRun
from hil.rundir.schema import CONTROLLER

STOP_CYCLES = 20  # SYNCs the stop sequence may take before it is given up


class ControllerNode(ControlCycles):
    """The controller on one bus; ``run()`` brings the plant up, runs the scenario, stops it.

    ``law``: the control law (default: the one ``scenario.controller`` names); ``recorder``:
    where each row (in ``self.schema``'s column order) and event goes, the node's
    ``hil.rundir.sink.NodeSink``, or None. Its state by concept (``hil.control.state``):
    ``phases``, where it is in its life; ``window``, the tick grid and how a cycle waits for
    its TPDOs; ``x``, the current SYNC's exchange with the plant.
    """

    role = "controller"

    def __init__(self, scenario: Scenario, network: Network, bus, mode: str, clock=None,
                 progress: Callable[[int, int], None] | None = None,
                 law=None, recorder=None):
        self.sc = scenario
        self.network = network
        self.bus = bus
        self._send_frame = frame_sender(bus)
        self.clock = clock if clock is not None else MonotonicClock()
        self.progress = progress
        self.law = law if law is not None else make_law(scenario.controller)
        # the law's adaptive parameters follow the fixed columns
        self.schema = CONTROLLER.extended(self.law.adaptive_names)
        self.recorder = recorder
        self.report = ControllerReport()
        self.t = 0.0  # the current cycle's time [s] (events, fault injection)
        self.stop_requested = threading.Event()  # Ctrl-C, SIGTERM: stop, then end the run
        self.on_start: Callable[[], None] | None = None  # called at time zero
        self.phases = PhaseLog()
        self.x = Exchange()
        m, period_s = scenario.master, scenario.controller.period_s
        # lockstep time is virtual: a TPDO is late only because a stalled machine delays it,
        # lost only because a fault of the scenario loses or holds it (all frame faults but
        # duplicate); only then does the controller give up on it before window.lost_s
        lossy = any(isinstance(f, HOLDING_FAULTS) for f in scenario.faults)
        # ... and then (or with duplicates) a TPDO can come after its cycle: _drain
        drains = mode == "lockstep" and any(isinstance(f, FRAME_FAULTS) for f in scenario.faults)
        self.window = Window(mode == "realtime", period_s, m.rx_deadline_fraction * period_s,
                             m.lockstep_rx_timeout_s if lossy else None, drains,
                             m.rx_poll_s if mode == "realtime" else 0.0)
        # the watchdog as the scenario gives it, or once the drive said its own (configure)
        self.supervisor = Supervisor(m.on_fault, m.watchdog_cycles or FALLBACK_WATCHDOG_CYCLES,
                                     period_s, self.event,
                                     lambda: self.watch.last_emcy() if self.watch else "",
                                     lateness_s=lambda: self.x.lateness_s)
        self.link: PlantLink | None = None
        self.watch: Watch | None = None
        self.beat = MasterHeartbeat(network.master.node_id, 0, 0.0)  # none before bring-up

    @property
    def started(self) -> bool:
        """From time zero (cycle 0) on."""
        return self.phases.started

    def _reject(self, kind: str, text: str) -> None:
        count_rejected(self.report.rejected_frames, kind, text, self.event)

    def event(self, kind: str, text: str) -> None:
        self.report.events.append((self.clock.now(), self.t, kind, text))
        if self.recorder is not None:
            self.recorder.event(self.t, max(self.x.tick, 0), kind, text)

    # -- start-up ----------------------------------------------------------------------
    def configure(self) -> PlantLink:
        raw = getattr(self.bus, "python_can", None) or self.bus  # canopen reads python-can
        with Master(raw, self.network, self.event) as master:
            cfg = master.configure(self.sc.controller.period_s, self.sc.drive.force_limit_n,
                                   lockstep=not self.window.realtime)
        if cfg.mode_display != MODE_CST:
            raise NodeError(f"{cfg.drive.name} reports mode of operation {cfg.mode_display} "
                            f"(0x6061), not {MODE_CST} (cyclic synchronous torque): set it "
                            "with an SDO write of 0x6060 in the network file")
        m = self.network.master
        self.link = PlantLink(cfg, m.sync_overflow)
        self.link.ready_syncs(frame_maker(self.bus))  # each slot's SYNC, ready at its tick
        self.beat = MasterHeartbeat(m.node_id, m.heartbeat_producer, self.clock.now())
        self.bus.own_ids = frozenset({0x000, 0x080, self.link.rpdo_id, self.beat.cob_id,
                                      *(0x600 + n for n in self.link.nodes)})
        if m.heartbeat_producer:
            self.event("nmt", f"master heartbeat 0x{self.beat.cob_id:03X} every "
                              f"{m.heartbeat_producer} ms")
        self.watch = Watch(self.link, self.network, self.clock.now(), self.event,
                           lambda: self.t)
        self._deadlines(cfg)
        return self.link

    def _deadlines(self, cfg) -> None:
        """The master's deadlines the scenario leaves unset, from what the network file and
        the drive declare (``hil.control.timing``), each said in an event."""
        sup, w = self.supervisor, self.window
        sup.watchdog_cycles, sup.watchdog_why = master_watchdog_cycles(
            self.sc.master.watchdog_cycles, cfg.drive_watchdog_syncs,
            self.network.master.heartbeat_multiplier)
        res_n = cfg.scaling.force_n_per_permille  # the drive's declared limits (0x6076, 0x6072)
        limit_n = cfg.scaling.force_limit_permille(self.sc.drive.force_limit_n) * res_n
        sup.force = ForceWatch(limit_n, res_n, self.sc.drive.delay_cycles, sup.watchdog_cycles)
        consumer_s = self.watch.limits.get(cfg.drive.params.node_id)
        if w.realtime:  # (lockstep: no silence is judged before lost_s)
            sup.verdict_cycles = verdict_cycles(consumer_s, self.sc.controller.period_s)
        w.lost_s, w.lost_why = lockstep_lost(consumer_s)
        self.event("timing", f"master watchdog {sup.watchdog_cycles} cycles "
                             f"({sup.watchdog_why}); drive heartbeat consumer time "
                             + (f"{consumer_s * 1e3:.0f} ms" if consumer_s else "none")
                             + (f"; lockstep: {w.lost_why}" if not w.realtime else ""))

    def _beat(self, now: float) -> None:
        """The master's heartbeat, due at ``now`` (``hil.control.heartbeat``); in lockstep
        held to go with the next SYNC."""
        self._send_frame(self.beat.cob_id, self.beat.data, not self.window.realtime)
        self.beat.sent_at(now)

    def _wait_tick(self, timer: CycleTimer, then=None) -> None:
        """Real time: waits for the next tick; sets ``x.tick``, its receive deadline and how
        late the timer woke. ``then``: the timer's call at the tick (``_sync_at_tick``).
        (Lockstep: the next tick is ``x.tick + 1``, at once.)"""
        x, tick = self.x, timer.wait(then)
        x.tick, x.deadline, x.lateness_s = (tick.index, tick.due + self.window.rx_deadline_s,
                                            tick.lateness_s)

    def _sync_at_tick(self, tick: int, due: float) -> None:
        """The SYNC of ``tick``, sent by the timer the moment the tick is due (real time,
        the control cycles), made before it (``link.sync_senders``): before anything else
        of the cycle, as nothing made after a sleep is quick (docs/benchmarks.md, "When the
        SYNC leaves"). None past the scenario's last cycle. Sets ``x.tick`` first (the
        run's clock of the faults and cues on the bus is the tick of the SYNC being sent),
        ``x.sent_late_s``, how late the SYNC was handed to the bus after its tick was due,
        and ``x.t_sync``, when the send returned."""
        if tick < self.window.end_tick:
            x, link, now = self.x, self.link, self.clock.now
            x.tick = tick
            x.sent_late_s = now() - due
            link.sync_senders[tick % link.slots]()
            x.t_sync = now()

    def _exchange(self, timer: CycleTimer, whole_period: bool = False) -> bool:
        """One tick outside the control cycles: SYNC and the TPDOs. True when the drive's
        TPDO came. ``whole_period`` (real time): the TPDOs are waited for until the next
        tick is due, not only to the cycles' receive deadline."""
        x, link = self.x, self.link
        if self.window.realtime:
            self._wait_tick(timer)
            if whole_period:
                x.deadline += self.window.period_s - self.window.rx_deadline_s
        else:
            x.tick += 1
        sent_wall = self.window.wall()
        data, counter = link.syncs[x.tick % link.slots]
        x.t_sync = self._send(0x080, data)
        self._receive(counter, sent_wall)
        x.t_rx = self.clock.now()
        if x.t_rx >= self.beat.due:
            self._beat(x.t_rx)
        return x.got_pos

    def enable(self, timer: CycleTimer) -> None:
        """CiA 402 enable at SYNCs, until a TPDO reports OPERATION ENABLED; that SYNC's
        tick stays ``x.tick`` (time zero), its values the first cycle's.

        The drive's time zero is the first SYNC at which it is enabled, and the master's
        must be that SYNC too: else each of the master's cycles pairs with another slot's
        row of the drive, and the drive ends its scenario a slot before the master. So in
        real time each TPDO is waited for until the next tick is due (no SYNC goes out
        meanwhile, so a late answer is still known as this SYNC's): a drive busy with its
        own enable answered that SYNC 0.86 periods after its tick, past the cycles' receive
        deadline, and the master took the next SYNC for time zero. Both nodes record the
        counter of their time zero's SYNC (``zero_sync_counter``); a run whose two differ
        fails (``hil.rundir.outcome``)."""
        x, controlword, state = self.x, DISABLE_VOLTAGE, None
        limit_ms = self.network.master.enable_time
        deadline = self.clock.now() + limit_ms / 1000
        while self.clock.now() < deadline:
            if self.stop_requested.is_set():  # the drive is not enabled for a run not to be
                raise StopRun("interrupted", "stopped by a signal before time zero")
            self.report.enable_cycles += 1
            if self._exchange(timer, whole_period=True):
                new = state_from_statusword(x.statusword)
                if new is not state:
                    state = new
                    self.event("state", f"drive reports {state.name} "
                                         f"(statusword 0x{x.statusword:04x})")
                if state is State.OPERATION_ENABLED and x.got_ang:
                    self.report.zero_sync_counter = self.link.syncs[x.tick % self.link.slots][1]
                    return
                controlword = next_controlword_towards_operation_enabled(state, controlword)
            self._send(self.link.rpdo_id, self.link.rpdo_data(controlword, 0.0))
        raise NodeError(f"the drive did not reach OPERATION_ENABLED within {limit_ms} ms of "
                        f"SYNCs (master.enable_time of the network file; last state: "
                        f"{state.name if state else 'no TPDO'})")

    def stop(self, timer: CycleTimer) -> None:
        """Quick stop, then Disable voltage, each until the drive confirms it."""
        for controlword, wanted in ((QUICK_STOP, State.QUICK_STOP_ACTIVE),
                                    (DISABLE_VOLTAGE, State.SWITCH_ON_DISABLED)):
            for _ in range(STOP_CYCLES):
                self._send(self.link.rpdo_id, self.link.rpdo_data(controlword, 0.0))
                self._exchange(timer)
                state = state_from_statusword(self.x.statusword)
                if state in (wanted, State.SWITCH_ON_DISABLED, State.FAULT):
                    self.event("state", f"stop: drive reports {state.name}")
                    break
            else:
                self.event("stop", f"drive did not confirm {wanted.name}")
        self._send(0x000, bytes((NMT_PRE_OPERATIONAL, 0)))

    # -- the run ---------------------------------------------------------------------------
    def run(self) -> ControllerReport:
        """Brings the plant up and runs the scenario; returns the report with its outcome
        (``hil.control.supervisor``). A drive that cannot be configured or enabled raises
        ``NodeError`` (outcome failed)."""
        rep, phases = self.report, self.phases
        if self.stop_requested.is_set():  # before anything was sent: nothing to stop
            rep.outcome, rep.reason = "interrupted", "stopped by a signal before the start-up"
            self.event("end", f"interrupted: {rep.reason}")
            phases.enter(Phase.ENDED)
            return rep
        rep.outcome = "failed"
        try:
            phases.enter(Phase.BRINGING_UP)
            self.configure()
            timer = CycleTimer(self.sc.controller.period_s, self.clock)
            self.x.tick = -1
            self.x.heard = self.clock.now()
            with no_collection():  # from the first SYNC to the last
                self._enable_run_stop(timer)
        finally:
            phases.enter(Phase.ENDED)
        sup = self.supervisor
        rep.drive_faults, rep.recoveries, rep.downtime_cycles = (sup.drive_faults,
                                                                 sup.recoveries,
                                                                 sup.downtime_cycles)
        rep.emcy = len(self.watch.emcy)
        if self.progress is not None:
            self.progress(self.sc.n_cycles, self.sc.n_cycles)
        return rep

    def _enable_run_stop(self, timer: CycleTimer) -> None:
        """ENABLING, RUNNING (the outcome from the cycles or the ``StopRun`` that ended
        them), then STOPPING, whatever ended the cycles but an error."""
        rep, phases = self.report, self.phases
        try:
            timer.start()
            phases.enter(Phase.ENABLING)
            self.enable(timer)
            completed = self._cycles(timer)
            rep.outcome, rep.reason = self.supervisor.outcome(completed)
            if not completed:
                rep.outcome, rep.reason = "interrupted", "stopped by a signal"
        except StopRun as stop:
            cause = self.watch.nmt_cause() if stop.outcome == "node_lost" else ""
            rep.outcome, rep.reason = stop.outcome, f"{cause}; {stop.reason}" if cause \
                else stop.reason
            self.event("end", f"{stop.outcome}: {rep.reason}")
        phases.enter(Phase.STOPPING)
        try:
            self.stop(timer)
        except StopRun as lost:  # a node that is gone does not confirm the stop
            self.event("stop", f"stop sequence not confirmed: {lost.reason}")
