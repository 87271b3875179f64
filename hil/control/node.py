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
   faults (else up to ``LOCKSTEP_LOST_S``); a TPDO that has not come by then is missing —,
   run the law (on a missing sample: the last command again), send the RPDO;
3. stop, within one period of the last cycle: Quick stop, then Disable voltage (by RPDO, at
   SYNCs), then NMT pre-operational.

A stop request (``stop_requested``: SIGTERM, Ctrl-C) ends the cycles before the next one and
runs step 3; during the start-up, the drive is not enabled (outcome ``interrupted``).

Heartbeats and EMCYs of the nodes are consumed all along: a node whose heartbeat is overdue
ends the run with a ``NodeError``. The law itself is the pure ``controller`` package.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable


from controller import make_law
from hil.bus.transport import frame_sender
from hil.canopen.master import Master
from hil.canopen.network import Network
from hil.canopen.cia301 import NMT_PRE_OPERATIONAL
from hil.config.faults import FRAME_FAULTS, HOLDING_FAULTS
from hil.config.scenario import Scenario
from hil.cycle import CycleTimer, MonotonicClock, no_collection
from hil.errors import FrameError, NodeError, StopRun
from hil.canopen.cia402 import (DISABLE_VOLTAGE, ENABLE_OPERATION, QUICK_STOP, State,
                              next_controlword_towards_operation_enabled, state_from_statusword)
from hil.control.link import PlantLink, Watch, drain
from hil.bus.rejected import count_rejected
from hil.control.report import ControllerReport
from hil.canopen.cia402 import MODE_CST
from hil.control.supervisor import Supervisor
from hil.rundir.schema import CONTROLLER

ENABLE_TIMEOUT_S = 5.0
STOP_CYCLES = 20  # SYNCs the stop sequence may take before it is given up
LOCKSTEP_LOST_S = 1.0  # lockstep: no TPDO at all for this long (wall time): node_lost


class ControllerNode:
    """The controller on one bus; ``run()`` brings the plant up, runs the scenario, stops it.

    ``law``: the control law (default: the one ``scenario.controller`` names); ``recorder``:
    where each row (in ``self.schema``'s column order) and event goes, the node's
    ``hil.rundir.sink.NodeSink``, or None.
    """

    role = "controller"

    def __init__(self, scenario: Scenario, network: Network, bus, mode: str, clock=None,
                 progress: Callable[[int, int], None] | None = None,
                 law=None, recorder=None):
        self.sc = scenario
        self.network = network
        self.mode = mode
        self.bus = bus
        self._send_frame = frame_sender(bus)
        self.clock = clock if clock is not None else MonotonicClock()
        self.progress = progress
        self.period = scenario.controller.period_s
        self.n_cycles = scenario.n_cycles
        self.law = law if law is not None else make_law(scenario.controller)
        # the law's adaptive parameters follow the fixed columns
        self.schema = CONTROLLER.extended(self.law.adaptive_names)
        self.recorder = recorder
        self.report = ControllerReport()
        self.statusword = 0
        self.x_m = self.phi_m = 0.0  # the last values received
        self.t, self.tick = 0.0, -1
        self.t_sync = self.t_rx = 0.0
        self.got_ang = False
        self.late = 0  # late TPDOs among the stale ones of the last receive window
        self.stop_requested = threading.Event()  # Ctrl-C, SIGTERM: stop, then end the run
        self.started = False  # from time zero on (cycle 0)
        self.on_start: Callable[[], None] | None = None  # called at time zero
        m = scenario.master
        self.rx_deadline = m.rx_deadline_fraction * self.period
        # lockstep time is virtual: a TPDO is late only because a stalled machine delays it,
        # lost only because a fault of the scenario loses or holds it (all frame faults but
        # duplicate); only then does the controller give up on it before LOCKSTEP_LOST_S
        lossy = any(isinstance(f, HOLDING_FAULTS) for f in scenario.faults)
        self.lockstep_rx_timeout = m.lockstep_rx_timeout_s if lossy else LOCKSTEP_LOST_S
        # ... and then (or with duplicates) a TPDO can come after its cycle: _drain
        self.drains = mode == "lockstep" and any(isinstance(f, FRAME_FAULTS)
                                                 for f in scenario.faults)
        self.heard = 0.0  # when the last fresh TPDO came
        self.supervisor = Supervisor(m.on_fault, m.watchdog_cycles, self.period, self.event,
                                     lambda: self.watch.last_emcy() if self.watch else "")
        self.link: PlantLink | None = None
        self.watch: Watch | None = None

    def _send(self, cob_id: int, data: bytes) -> float:
        # lockstep: the RPDO goes with the next frame, the next SYNC (the drive acts on it
        # only then), in one system call: the drive wakes once for both (hil.bus.base)
        more = self.mode == "lockstep" and self.link is not None and cob_id == self.link.rpdo_id
        self._send_frame(cob_id, data, more)
        return self.clock.now()

    def _reject(self, kind: str, text: str) -> None:
        count_rejected(self.report.rejected_frames, kind, text, self.event)

    def event(self, kind: str, text: str) -> None:
        self.report.events.append((self.clock.now(), self.t, kind, text))
        if self.recorder is not None:
            self.recorder.event(self.t, max(self.tick, 0), kind, text)

    # -- start-up ----------------------------------------------------------------------
    def configure(self) -> PlantLink:
        raw = getattr(self.bus, "python_can", None) or self.bus  # canopen reads python-can
        with Master(raw, self.network, self.event) as master:
            cfg = master.configure(self.period, self.sc.drive.force_limit_n)
        if cfg.mode_display != MODE_CST:
            raise NodeError(f"{cfg.drive.name} reports mode of operation {cfg.mode_display} "
                            f"(0x6061), not {MODE_CST} (cyclic synchronous torque): set it "
                            "with an SDO write of 0x6060 in the network file")
        self.link = PlantLink(cfg, self.network.master.sync_overflow)
        self.bus.own_ids = frozenset({0x000, 0x080, self.link.rpdo_id,
                                      *(0x600 + n for n in self.link.nodes)})
        self.watch = Watch(self.link, self.network, self.clock.now(), self.event)
        heartbeat_s = self.watch.limits.get(cfg.drive.params.node_id)
        if heartbeat_s and self.mode == "realtime":  # (lockstep: LOCKSTEP_LOST_S decides)
            self.supervisor.verdict_cycles = math.ceil(heartbeat_s / self.period)
        return self.link

    def _next_tick(self, timer: CycleTimer, realtime: bool) -> tuple[float | None, float]:
        """Waits for the next tick (real time); returns (receive deadline, lateness)."""
        if not realtime:
            self.tick += 1
            return None, 0.0
        tick = timer.wait()
        self.tick = tick.index
        return tick.due + self.rx_deadline, tick.lateness_s

    def _receive(self, deadline: float | None, counter: int,
                 sent_wall: float = 0.0) -> tuple[bool, bool, int]:
        """The TPDOs of the SYNC just sent, until both came or ``deadline`` (lockstep: None,
        ``master.lockstep_rx_timeout_s`` of wall time; ``StopRun`` node_lost once no TPDO came
        for ``LOCKSTEP_LOST_S``); other frames go to the heartbeat/EMCY consumer. Returns
        (drive TPDO, encoder TPDO, stale TPDOs) and keeps the values in ``self.x_m``,
        ``self.phi_m`` and ``self.statusword``.

        Stale is a TPDO that does not answer this SYNC: its SYNC counter echo (0x2000)
        differs, or (real time) it was received before the SYNC was sent (``sent_wall``, on
        the clock of the frames' receive timestamps): a late answer to an earlier SYNC, which
        came after that cycle's deadline. Without this check such a TPDO would pass for this
        cycle's, and the loop would run one cycle behind from then on, unnoticed. How many of
        the stale ones were late: ``self.late``."""
        link, watch, recv, now_fn = self.link, self.watch, self.bus.recv, self.clock.now
        tpdo_id, enc_id = link.tpdo_id, link.enc_id
        got_pos = got_ang = False
        stale = late = 0
        limit = now_fn() + self.lockstep_rx_timeout if deadline is None else deadline
        while not (got_pos and got_ang):
            remaining = limit - now_fn()
            msg = recv(remaining if remaining > 0 else 0.0)  # (a frame that came during a stall)
            if msg is None:
                if deadline is None and now_fn() - self.heard >= LOCKSTEP_LOST_S:
                    raise StopRun("node_lost", f"no TPDO from the plant for "
                                               f"{now_fn() - self.heard:.1f} s (SYNC tick "
                                               f"{self.tick}, lockstep)")
                break
            mid = msg.arbitration_id
            if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
                self._other(msg)
                continue
            try:
                if (mid == tpdo_id or mid == enc_id) and 0.0 < msg.timestamp < sent_wall:
                    stale += 1
                    late += 1
                elif mid == tpdo_id:
                    sw, x, fresh = link.drive_values(bytes(msg.data), counter)
                    if fresh:
                        got_pos, self.x_m, self.statusword = True, x, sw
                    else:
                        stale += 1
                elif mid == enc_id:
                    phi, fresh = link.angle(bytes(msg.data), counter)
                    if fresh:
                        got_ang, self.phi_m = True, phi
                    else:
                        stale += 1
                else:
                    self._other(msg)
            except FrameError as exc:
                self._reject("malformed", str(exc))
            if deadline is not None and now_fn() >= deadline:
                break
        if got_pos or got_ang:
            self.heard = now_fn()
        watch.check(now_fn())
        self.late = late
        return got_pos, got_ang, stale

    def _other(self, msg) -> None:
        """A frame that is no TPDO of the plant's: a heartbeat or an EMCY, else rejected."""
        mid = msg.arbitration_id
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            self._reject("extended" if msg.is_extended_id else "remote"
                         if msg.is_remote_frame else "error", f"0x{mid:X}")
        elif not self.watch.on_frame(mid, bytes(msg.data), self.clock.now()):
            self._reject("unknown_id", f"0x{mid:03X}")

    def _drain(self) -> int:
        """Lockstep with frame faults, before a SYNC: what came after the last receive gave
        up. A TPDO then is of an earlier SYNC (later than ``master.lockstep_rx_timeout_s``, or
        a duplicate): dropped, so that it is not taken for the next SYNC's, and counted stale.
        (Without frame faults a TPDO waiting then can only be the drive's answer to a second
        source's SYNC that came with the master's next counter: the answer to its slot.)"""
        return drain(self.bus, self.link, self._other, self._reject)

    def _exchange(self, timer: CycleTimer, realtime: bool) -> bool:
        """One tick outside the control cycles: SYNC and the TPDOs. True when the drive's
        TPDO came."""
        deadline, _ = self._next_tick(timer, realtime)
        sent_wall = time.time() if realtime else 0.0
        self.t_sync = self._send(0x080, self.link.sync_data(self.tick))
        got_pos, self.got_ang, _ = self._receive(deadline, self.link.counter(self.tick),
                                                 sent_wall)
        self.t_rx = self.clock.now()
        return got_pos

    def enable(self, timer: CycleTimer, realtime: bool) -> None:
        """CiA 402 enable at SYNCs, until a TPDO reports OPERATION ENABLED; that SYNC's
        tick stays ``self.tick`` (time zero), its values the first cycle's."""
        controlword, state = DISABLE_VOLTAGE, None
        deadline = self.clock.now() + ENABLE_TIMEOUT_S
        while self.clock.now() < deadline:
            if self.stop_requested.is_set():  # the drive is not enabled for a run not to be
                raise StopRun("interrupted", "stopped by a signal before time zero")
            self.report.enable_cycles += 1
            if self._exchange(timer, realtime):
                new = state_from_statusword(self.statusword)
                if new is not state:
                    state = new
                    self.event("state", f"drive reports {state.name} "
                                         f"(statusword 0x{self.statusword:04x})")
                if state is State.OPERATION_ENABLED and self.got_ang:
                    return
                controlword = next_controlword_towards_operation_enabled(state, controlword)
            self._send(self.link.rpdo_id, self.link.rpdo_data(controlword, 0.0))
        raise NodeError(f"the drive did not reach OPERATION_ENABLED within {ENABLE_TIMEOUT_S} "
                        f"s of SYNCs (last state: {state.name if state else 'no TPDO'})")

    def stop(self, timer: CycleTimer, realtime: bool) -> None:
        """Quick stop, then Disable voltage, each until the drive confirms it."""
        for controlword, wanted in ((QUICK_STOP, State.QUICK_STOP_ACTIVE),
                                    (DISABLE_VOLTAGE, State.SWITCH_ON_DISABLED)):
            for _ in range(STOP_CYCLES):
                self._send(self.link.rpdo_id, self.link.rpdo_data(controlword, 0.0))
                self._exchange(timer, realtime)
                state = state_from_statusword(self.statusword)
                if state in (wanted, State.SWITCH_ON_DISABLED, State.FAULT):
                    self.event("state", f"stop: drive reports {state.name}")
                    break
            else:
                self.event("stop", f"drive did not confirm {wanted.name}")
        self._send(0x000, bytes((NMT_PRE_OPERATIONAL, 0)))

    # -- the cycle ------------------------------------------------------------------------
    def run(self) -> ControllerReport:
        """Brings the plant up and runs the scenario; returns the report with its outcome
        (``hil.control.supervisor``). A drive that cannot be configured or enabled raises
        ``NodeError`` (outcome failed)."""
        rep = self.report
        if self.stop_requested.is_set():  # before anything was sent: nothing to stop
            rep.outcome, rep.reason = "interrupted", "stopped by a signal before the start-up"
            self.event("end", f"interrupted: {rep.reason}")
            return rep
        rep.outcome = "failed"
        link = self.configure()
        realtime = self.mode == "realtime"
        timer = CycleTimer(self.period, self.clock)
        self.tick = -1
        self.heard = self.clock.now()
        with no_collection():  # from the first SYNC to the last
            try:
                timer.start()
                self.enable(timer, realtime)
                completed = self._cycles(link, timer, realtime)
                rep.outcome, rep.reason = self.supervisor.outcome(completed)
                if not completed:
                    rep.outcome, rep.reason = "interrupted", "stopped by a signal"
            except StopRun as stop:
                rep.outcome, rep.reason = stop.outcome, stop.reason
                self.event("end", f"{stop.outcome}: {stop.reason}")
            try:
                self.stop(timer, realtime)
            except StopRun as lost:  # a node that is gone does not confirm the stop
                self.event("stop", f"stop sequence not confirmed: {lost.reason}")
        sup = self.supervisor
        rep.drive_faults, rep.recoveries, rep.downtime_cycles = (sup.drive_faults,
                                                                 sup.recoveries,
                                                                 sup.downtime_cycles)
        rep.emcy = len(self.watch.emcy)
        if self.progress is not None:
            self.progress(self.n_cycles, self.n_cycles)
        return rep

    def _cycles(self, link: PlantLink, timer: CycleTimer, realtime: bool) -> bool:
        """The control cycles; False when a stop was requested before the last one."""
        rep, sup, law, ref, period = self.report, self.supervisor, self.law, self.sc.reference, \
            self.period
        rpdo_id, rpdo_data, send = link.rpdo_id, link.rpdo_data, self._send
        receive, now_fn, recorder = self._receive, self.clock.now, self.recorder
        wall = time.time if realtime else float  # float(): 0.0, no check in lockstep
        nan = float("nan")
        k0 = self.tick  # the tick whose TPDOs said enabled: cycle 0
        skipped0 = timer.skipped
        self.started = True
        if self.on_start is not None:
            self.on_start()
        t_sync, t_rx, lateness = self.t_sync, self.t_rx, 0.0
        got_pos = got_ang = True
        stale = 0
        k = 0
        u = 0.0  # the last command: held while the samples are missing
        while k < self.n_cycles:
            if self.stop_requested.is_set():
                self.event("stop", f"stop requested at t = {k * period:.3f} s")
                return False
            if k:  # cycle 0 is the SYNC that found the drive enabled
                deadline, lateness = self._next_tick(timer, realtime)
                k, skipped = self.tick - k0, self.tick - k0 - k  # k: the next cycle
                rep.skipped_ticks = timer.skipped - skipped0  # ticks with no SYNC
                if k >= self.n_cycles:
                    break
                if skipped:  # no sample at the ticks skipped either
                    law.hold(skipped)
                drained = self._drain() if self.drains else 0
                sent_wall = wall()
                t_sync = send(0x080, link.sync_data(self.tick))
                got_pos, got_ang, stale = receive(deadline, link.counter(self.tick), sent_wall)
                stale += drained
                t_rx = now_fn()
            self.t = t = k * period
            x_m, phi_m = self.x_m, self.phi_m
            missing = (not got_pos) + (not got_ang)
            if missing:
                rep.missing_tpdos += missing
                self.event("missing", f"SYNC {k}: {missing} TPDO(s) not received in time")
            if stale:
                rep.stale_frames += stale
                rep.late_tpdos += self.late
                self.event("stale", f"SYNC {k}: {stale} stale TPDO(s)")
            recovering = sup.cycle(k, got_pos, self.statusword)
            x_d, x_d_dot, x_d_ddot = ref(t)
            c0 = time.perf_counter()
            if recovering is None:
                if sup.resumed:
                    law.reset_estimates()  # no velocity from the gap
                if missing:  # no sample: the last command again, the law not stepped
                    law.hold()
                    internals = (nan,) * 6
                else:
                    u = law.step(x_m, phi_m, x_d, x_d_dot, x_d_ddot)
                    s = law.last
                    internals = (s.sigma, s.sigma_dot, s.x_dot, s.phi_dot, s.w_n,
                                 s.switching_n)
                controlword = ENABLE_OPERATION
            else:  # the drive is down: no force, the controlword that brings it back
                u, internals, controlword = 0.0, (nan,) * 6, recovering
            compute = time.perf_counter() - c0
            t_tx = send(rpdo_id, rpdo_data(controlword, u))
            slack = (timer.t0 + (k0 + k + 1) * period - t_tx) if realtime else nan
            # CONTROLLER's column order, then the law's adaptive parameters
            row = (k, t, x_m, phi_m, x_d, x_d_dot, x_d_ddot, u, *internals, self.statusword,
                   lateness * 1e6, (t_rx - t_sync) * 1e6 if not missing else nan,
                   compute * 1e6, slack * 1e6, stale, missing, t_sync, *law.adaptive_values())
            rep.cycles += 1
            if recorder is not None:
                recorder.record(row)
            if self.progress is not None and k % 250 == 0:
                self.progress(k, self.n_cycles)
            k += 1
        return True
