"""The simulated plant on the bus: the crane FMU behind a CiA 402 servo drive (node 1) and a
CiA 406 rope-angle encoder (node 2), two standard CANopen slaves any master can run.

Both boot into PRE-OPERATIONAL with a boot-up message, answer NMT, SDO and send their
heartbeat (``hil.canopen.slave``); PDOs exist only in OPERATIONAL and follow the mapping the
object dictionary holds. With the synchronous PDOs of the default network file, on SYNC k:

1. advance the FMU to SYNC k's time, with the force in effect since SYNC k-1;
2. act on the RPDO received since SYNC k-1 (a synchronous RPDO acts at the next SYNC): the
   controlword, the target force;
3. put into effect, until SYNC k+1, the target clipped to the max torque 0x6072, if the
   drive is OPERATION ENABLED in cyclic synchronous torque;
4. send the TPDOs with the state at SYNC k (statusword after step 2, torque actual after
   step 3), once no other frame is waiting: after a stall of the drive, only the last of
   the SYNCs waiting is answered; then (not in the master's round trip) the disturbances
   until SYNC k+1 and the row.

A command computed from the state at SYNC k thus acts from SYNC k+1 on: one cycle of delay,
as in the MIL run; ``drive.delay_cycles`` d > 1 holds each target d - 1 more SYNCs (as MIL
does; d = 0 is MIL only). Time zero is the first SYNC at which the drive is enabled in mode
10 (before it: the crane at rest, no row); ``run.duration_s`` later the plant stays frozen
and SYNCs are still answered. The node's life is one phase (``hil.drive.phase``: WAITING,
RUNNING, OVER, OWN_TIMER, ENDED) whose moves are written down there.

A SYNC slot advances the plant by the nominal period (the scenario's: the run's time base)
in ``lockstep``, by the wall time since the last SYNC in ``realtime`` (a late SYNC hurts as
on hardware). The period the SYNC consumer expects is the drive's own 0x1006 (communication
cycle period, us), as a CiA 301 device's: the master writes it by SDO; when nothing did, the
EDS default 0 expects none (no SYNC is judged by its time, and the no-SYNC watchdog waits
``drive.lockstep_sync_timeout_s``, as in lockstep). Every SYNC steps the drive, as a real
one's; a SYNC counter (CiA 301, 1..0x1019) counts lost slots, and a repeated or old SYNC, or
a second source's, steps nothing (``hil.drive.sync``).

The watchdog (``hil.drive.watchdog``, while enabled) starts the fault reaction with its EMCY;
if SYNCs have stopped, the crane runs on the drive's own timer to the scenario's end.
"""

from __future__ import annotations

import threading
from contextlib import closing

from hil.bus.rejected import count_rejected
from hil.bus.transport import frame_sender
from hil.canopen.cia402 import QUICK_STOP, State
from hil.canopen.network import Network
from hil.config.scenario import Scenario, hil_problems
from hil.cycle import MonotonicClock, no_collection
from hil.drive.answer import PendingAnswer
from hil.drive.crane import Crane
from hil.drive.devices import Devices
from hil.drive.idle import BetweenFrames, OwnTimer
from hil.drive.phase import Phase, check_move
from hil.drive.report import DriveReport
from hil.drive.sync import SyncGate
from hil.drive.watchdog import Watchdog
from hil.errors import ConfigError, FrameError

WAITING, RUNNING, OVER, OWN_TIMER, ENDED = (Phase.WAITING, Phase.RUNNING, Phase.OVER,
                                            Phase.OWN_TIMER, Phase.ENDED)


class DriveNode(BetweenFrames):
    """The drive and the encoder on one bus. ``run()`` returns when the run is over."""

    role = "drive"

    def __init__(self, scenario: Scenario, fmu_path, network: Network, bus, mode: str,
                 clock=None, exit_on_disable: bool = True, recorder=None):
        """``recorder``: where each row (in DRIVE's column order) and event goes: the node's
        ``hil.rundir.sink.NodeSink`` (streamed to disk), or None (kept nowhere: tests pass a
        collector)."""
        if problems := hil_problems(scenario):
            raise ConfigError("scenario", problems)
        self.sc = scenario
        self.mode = mode
        self.bus = bus
        self.clock = clock if clock is not None else MonotonicClock()
        self.exit_on_disable = exit_on_disable
        self.recorder = recorder
        self.report = DriveReport()
        self.stop_event = threading.Event()
        d = scenario.drive
        self.period = scenario.period_s  # nominal [s]: lockstep's slot, the own timer's tick
        self.n_cycles = scenario.n_cycles
        self.crane = Crane(scenario, fmu_path)
        # the SYNC consumer: its expected period and no-SYNC time follow 0x1006
        self.watchdog = Watchdog(d.watchdog_cycles, d.lockstep_sync_timeout_s)
        self.sync = SyncGate(0.0, mode == "lockstep",
                             lambda: self.servo.value(0x1019))  # which SYNCs step the crane
        self.t, self.seq = 0.0, -1
        self.phase = WAITING
        self.answer = PendingAnswer()
        self.own = OwnTimer()
        self.devices = Devices(network, bus, frame_sender(bus), self.event,
                               on_sync=self.on_sync, reject=self._reject,
                               transitions=self._transitions, switched_off=self._switched_off,
                               timing=self._set_timing, delay_cycles=d.delay_cycles,
                               watchdog_cycles=d.watchdog_cycles)
        self.servo = self.devices.servo

    @property
    def started(self) -> bool:
        """Time zero has passed."""
        return self.phase is not WAITING

    @property
    def ended(self) -> bool:
        return self.phase is ENDED

    @property
    def encoder(self):
        return self.devices.encoder

    def _move(self, new: Phase, kind: str = "", text: str = "") -> None:
        check_move(self.phase, new)
        self.phase = new
        if kind:
            self.event(kind, text)

    # -- what the servo tells --------------------------------------------------------------
    def event(self, kind: str, text: str) -> None:
        self.report.events.append((self.clock.now(), self.t, kind, text))
        if self.recorder is not None:
            self.recorder.event(self.t, max(self.seq, 0), kind, text)

    def _transitions(self, transitions) -> None:
        for tr in transitions:
            source = tr.source.name if tr.source else "START"
            self.event("state", f"transition {tr.number}: {source} -> {tr.target.name}")
            if tr.target is State.OPERATION_ENABLED:  # armed from now (again: after a reset)
                if self.watchdog.tripped:
                    self.event("watchdog_rearmed", "re-armed: the drive is enabled again")
                self.watchdog.rearm(self.clock.now())

    def _switched_off(self) -> None:
        """A master's stop sequence ends with Disable voltage to a switched-on drive: after
        time zero, the run is over (``exit_on_disable``)."""
        if self.exit_on_disable and self.phase in (RUNNING, OVER, OWN_TIMER):
            self._move(ENDED)

    def _set_timing(self, period_us: int, sync_loss: int, rpdo_timeout: int) -> None:
        """0x1006 (the SYNC period expected [us], 0: none), 0x2002, 0x2003 written or reset."""
        self.sync.period_s = period_us * 1e-6
        timed = self.sync.period_s if self.mode != "lockstep" else 0.0
        self.watchdog.set_timing(timed, sync_loss, rpdo_timeout,
                                 self.sc.drive.lockstep_sync_timeout_s)

    # -- frames -----------------------------------------------------------------------
    def _reject(self, kind: str, text: str) -> None:
        count_rejected(self.report.rejected_frames, kind, text, self.event)

    def on_frame(self, msg, now: float) -> None:
        self.report.frames_in += 1
        if self.answer.row is not None:  # a frame before the last SYNC's answer
            self._finish_sync()
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            kind = ("extended" if msg.is_extended_id else
                    "remote" if msg.is_remote_frame else "error")
            self._reject(kind, f"0x{msg.arbitration_id:X}")
            return
        handler = self.devices.dispatch.get(msg.arbitration_id)  # (an RPDO: the servo's)
        try:
            if handler is None:
                self._reject("unknown_id", f"0x{msg.arbitration_id:03X}")
            else:
                handler(bytes(msg.data), now)
        except FrameError as exc:
            self._reject("malformed", str(exc))
        if self.devices.event_driven:
            self.devices.send_event_tpdos(now)

    # -- the cycle ----------------------------------------------------------------------
    def on_sync(self, data: bytes, now: float) -> None:
        rep, devices, servo, phase = self.report, self.devices, self.servo, self.phase
        if len(data) > 1:
            raise FrameError(f"SYNC with {len(data)} data bytes (0 or 1)")
        counter = data[0] if data else None
        prev_wall = self.sync.last_wall
        verdict = self.sync.judge(counter, now, phase is RUNNING, servo.rpdo.fresh)
        for kind, text in verdict.rejected:  # counted and recorded, never fatal
            rep.rejected_syncs += 1
            self.event(kind, text)
        if verdict.held:
            self.event("sync_held", verdict.held)
        if verdict.rate:
            self.event("sync_rate", verdict.rate)
        if not verdict.slots:
            return
        rep.syncs += 1
        if devices.dirty:
            devices.rebuild()
        if phase is OWN_TIMER:
            self._sync_on_own_timer(counter, now)
            return
        slots, on_time, dt = verdict.slots, True, 0.0
        if phase is RUNNING:
            if self.seq + slots >= self.n_cycles:
                self._move(OVER, "scenario_end", f"scenario over after {self.n_cycles} "
                                                 "cycles: the crane stays where it is")
            else:
                if verdict.lost:
                    rep.lost_syncs += verdict.lost
                    self.event("sync_lost", f"{verdict.lost} SYNC slot(s) lost before "
                                             f"slot {self.seq + slots}")
                self.seq += slots
                dt = self.period * slots if self.mode == "lockstep" else now - prev_wall
                self._advance(dt)
                on_time = servo.rpdo.fresh or not devices.rpdo_synchronous
                if not on_time and servo.force_enabled:
                    rep.deadline_misses += 1
                    self.event("deadline_miss", f"no RPDO before SYNC slot {self.seq}")
                if self.watchdog.on_sync(on_time or not servo.sm.force_enabled):
                    self._trip()
        servo.take_rpdo(slots, judged=not (phase is RUNNING and self.phase is OVER))
        x, phi, x_dot, phi_dot = self.crane.plant.outputs()
        self.crane.put_into_effect(servo, devices.scaling.force_n_per_permille, x_dot)
        self._report_state(x, phi, x_dot, counter)
        self.answer.row = (x, phi, x_dot, phi_dot, dt, on_time, now)
        self._answer()
        if not self.answer.deferred:
            self._finish_sync()

    def _sync_on_own_timer(self, counter: int | None, now: float) -> None:
        """The own timer steps the crane; a SYNC gets the state reported. The SYNC that finds
        the drive enabled again (after a fault reset) ends the own timer: the own ticks its
        slot still lacks run first (``_own_ticks_to``), so that the SYNC after it steps the
        next slot as the master counts it."""
        self.servo.take_rpdo()
        back = self.phase is OWN_TIMER and self.servo.force_enabled
        if back:
            self._own_ticks_to(self._slot_of(counter, now), now)
        self._report_state(*self.crane.plant.outputs()[:3], counter)
        self._answer()
        if back and self.phase is OWN_TIMER:
            self._move(RUNNING, "own_timer", "SYNC back and the drive enabled: the own timer "
                                             "stops")

    def _finish_sync(self) -> None:
        """The end of step 4 of the last SYNC, once its TPDOs are out (or another frame came)."""
        x, phi, x_dot, phi_dot, dt, on_time, now = self.answer.row
        self.answer.row = None
        zero = self.phase is WAITING and self.servo.force_enabled
        if zero:
            self.seq, self.t = 0, 0.0
            self.report.zero_sync_counter = self.sync.last_counter or 0
            self._move(RUNNING, "start", "enabled in cyclic synchronous torque: time zero")
        self.crane.take_inputs(self.t)
        if dt > 0.0 or zero:  # a SYNC that stepped the crane, or time zero
            self._record(x, phi, x_dot, phi_dot, dt, on_time, now)

    def _answer(self) -> None:
        """The TPDOs of the SYNC just taken: at once, or, in ``run``, once no other frame is
        waiting (real time). A SYNC waiting behind this one means the master gave up on its
        TPDOs (it sends the next SYNC only then): answering both would hand it TPDOs of an old
        SYNC as fresh ones after a stall of the drive, so only the last one is answered. A
        drive that stays behind (frames always waiting) answers the last SYNC it took half a
        period after the first unanswered one. In lockstep every SYNC taken is answered (the
        master waits for it, which may be to a second source's that took the slot)."""
        answer = self.answer
        if not answer.deferred:
            self.devices.send_tpdos()
        elif not answer.since:
            answer.since = self.clock.now()

    def _send_answer(self) -> None:
        self.answer.since = 0.0
        self.devices.send_tpdos()
        if self.answer.row is not None:
            self._finish_sync()

    def _report_state(self, x: float, phi: float, x_dot: float, counter: int | None) -> None:
        servo, devices = self.servo, self.devices
        scaling, encoder = devices.scaling, devices.encoder
        x, phi = self.crane.noise.measured(self.seq, x, phi)  # cycle 0 until time zero
        servo.position_increments = x / scaling.position_m_per_increment
        servo.velocity_increments_s = x_dot / scaling.position_m_per_increment  # 0x606C
        servo.torque_permille = self.crane.applied_n / scaling.force_n_per_permille
        encoder.phi_rad = phi
        servo.sync_counter = encoder.sync_counter = counter or 0

    def _advance(self, dt: float) -> None:
        self.crane.step(dt)
        self.t = self.seq * self.period if self.mode == "lockstep" else self.t + dt

    def _record(self, x, phi, x_dot, phi_dot, dt, on_time, now) -> None:
        crane = self.crane
        ex, ep, m = crane.inputs
        # DRIVE's column order
        row = (self.seq, self.t, x, phi, x_dot, phi_dot, crane.applied_n, ex, ep, m,
               self.servo.statusword, dt, on_time, self.phase is OWN_TIMER, now)
        self.report.cycles += 1
        if self.recorder is not None:
            self.recorder.record(row)

    def _trip(self) -> None:
        self.report.watchdog_trips += 1
        self.event("watchdog", f"watchdog tripped: {self.watchdog.reason}; fault reaction "
                                f"{self.sc.drive.fault_reaction}")
        self.servo.fault(self.watchdog.code, self.watchdog.reason)
        self.crane.applied_n = self.crane.reaction_n(self.servo.sm.state,
                                                     self.crane.plant.outputs()[2])

    # -- main loop --------------------------------------------------------------------------
    def _finished(self) -> bool:
        """Stopped, ended, or the master lost before time zero (``on_idle``)."""
        return (self.stop_event.is_set() or self.phase is ENDED
                or self.phase is WAITING and self.watchdog.tripped and self.exit_on_disable)

    def run(self, startup_timeout_s: float = 60.0) -> DriveReport:
        """Serves the bus until the master disables the drive after the run, the own timer
        reaches the scenario's end, or ``stop_event`` is set."""
        clock, answer = self.clock, self.answer
        started_wall = clock.now()
        self.devices.power_on()
        self.bus.own_ids = own = self.devices.own_ids
        answer.deferred = self.mode == "realtime"
        with no_collection(), closing(self.crane.plant):
            while not self._finished():
                if answer.since:  # the TPDOs wait only for what is queued already
                    if (msg := self.bus.recv(0.0)) is None:
                        self._send_answer()
                        continue
                else:
                    now, msg = clock.now(), None
                    if self._polls(now):
                        msg = self.bus.recv(0.0)
                        if msg is None and clock.now() != now:  # (a test's clock stands still)
                            continue
                    if msg is None:
                        msg = self.bus.recv(self._timeout(now, self.devices.poll(now)))
                now = clock.now()
                if msg is None:  # the wait's "nothing" is older than ``now``: on_idle must
                    msg = self.bus.recv(0.0)  # judge the bus as it is at ``now`` (a CPU
                    # stopped between the two has the SYNCs of the stop queued)
                if msg is not None:
                    self.on_frame(msg, now)
                    if self.devices.own_ids is not own:  # (rebuilt)
                        self.bus.own_ids = own = self.devices.own_ids
                    if answer.since and now - answer.since >= 0.5 * self.period:
                        self._send_answer()  # behind for long: the last SYNC's TPDOs now
                elif self.phase is not WAITING or self.servo.sm.force_enabled:
                    self.on_idle(now)
                elif now - started_wall > startup_timeout_s:
                    self.event("timeout", f"no master started the drive in "
                                           f"{startup_timeout_s} s")
                    break
            if answer.since:
                self._send_answer()
            if self.stop_event.is_set() and self.servo.sm.state is State.OPERATION_ENABLED:
                self.servo.controlword(QUICK_STOP)  # stopped from outside: the drive stops
                self.event("stop", "stopped by a signal: quick stop")
        rep = self.report
        rep.sdo_requests = sum(s.sdo_requests for s in self.devices.slaves)
        rep.sync_jitter_max_us, rep.sync_jitter_rms_us = self.sync.jitter_us()
        return rep
