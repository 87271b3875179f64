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
and SYNCs are still answered. A SYNC slot advances the plant by the nominal period in
``lockstep``, by the wall time since the last SYNC in ``realtime`` (a late SYNC hurts as on
hardware). A SYNC counter (CiA 301, 1..0x1019) counts lost slots; a repeated or old SYNC, or
a second source's, steps nothing (``hil.drive.sync``).

The watchdog (no SYNC, or no RPDO in time, for N cycles, while enabled) starts the fault
reaction and the drive sends an EMCY; if SYNCs have stopped, the drive runs the crane on its
own timer to the end of the scenario, so the motion after the fault is still recorded.
"""

from __future__ import annotations

import math
import threading
from contextlib import closing

from hil.bus.transport import frame_sender
from hil.canopen.network import Network
from hil.config.scenario import Scenario, hil_problems
from hil.cycle import MonotonicClock, no_collection
from hil.errors import ConfigError, FrameError
from hil.canopen.cia402 import (QUICK_STOP, SWITCHED_ON_STATES, Command, State,
                              command_from_controlword)
from hil.drive.devices import Devices
from hil.bus.rejected import count_rejected
from hil.drive.report import DriveReport
from hil.canopen.cia301 import EMCY_COMMUNICATION
from hil.drive.sync import SyncGate
from hil.drive.watchdog import Watchdog
from hil.plant.effects import CommandDelay, clip
from hil.plant.fmu import open_plant
from hil.rundir.schema import DRIVE


class DriveNode:
    """The drive and the encoder on one bus. ``run()`` returns when the run is over."""

    role = "drive"

    def __init__(self, scenario: Scenario, fmu_path, network: Network, bus, mode: str,
                 clock=None, exit_on_disable: bool = True, recorder=None):
        """``recorder``: where each row (in DRIVE's column order) and event goes: the node's
        ``hil.rundir.sink.NodeSink`` (streamed to disk), or None (kept nowhere: tests pass a
        collector)."""
        self.sc = scenario
        self.schema = DRIVE
        self.mode = mode
        self.bus = bus
        self.clock = clock if clock is not None else MonotonicClock()
        self.exit_on_disable = exit_on_disable
        self.recorder = recorder
        self.report = DriveReport()
        self.stop_event = threading.Event()
        d = scenario.drive
        self.period = scenario.controller.period_s
        self.n_cycles = scenario.n_cycles
        self.t_end = scenario.end_time_s
        self.plant = open_plant(scenario, fmu_path)
        self.eta_x, self.eta_phi = scenario.disturbance_signals()
        # N SYNCs missed: none for N + 1/2 periods (a SYNC 2 ms late is not 3 lost)
        sync_timeout = (d.lockstep_sync_timeout_s if mode == "lockstep"
                        else (d.watchdog_cycles + 0.5) * self.period)
        self.watchdog = Watchdog(d.watchdog_cycles, sync_timeout)
        self.t, self.seq = 0.0, -1
        self.started = self.ended = self.own_timer = self.over = False
        self.sync = SyncGate(self.period, mode == "lockstep",
                             lambda: self.servo.value(0x1019))  # which SYNCs step the crane
        self.rpdo_fresh = False   # an RPDO arrived since the last SYNC
        self._pending = None      # (pdo, values) of a synchronous RPDO: acts at the next SYNC
        self._last_controlword: int | None = None
        self.applied = 0.0        # force in effect [N]
        if problems := hil_problems(scenario):
            raise ConfigError("scenario", problems)
        self._delay = CommandDelay(d.delay_cycles - 1)  # the targets held after the first
        self.inputs = (0.0, 0.0, scenario.payload(0.0))
        self._next_own_tick = math.inf
        self.defer_answers = False  # (_answer)
        self.answer_due = 0.0       # since when an answer waits (0: none)
        self._unfinished = None     # (_finish_sync)
        self._send = frame_sender(bus)  # (cob_id, data)
        self.devices = Devices(network, bus, self._send, self.event, self._transitions,
                               on_sync=self.on_sync, on_rpdo=self.on_rpdo)
        self.servo, self.encoder = self.devices.servo, self.devices.encoder

    # -- frames -----------------------------------------------------------------------
    def event(self, kind: str, text: str) -> None:
        self.report.events.append((self.clock.now(), self.t, kind, text))
        if self.recorder is not None:
            self.recorder.event(self.t, max(self.seq, 0), kind, text)

    def _transitions(self, transitions) -> None:
        for tr in transitions:
            source = tr.source.name if tr.source else "START"
            self.event("state", f"transition {tr.number}: {source} -> {tr.target.name}")
            if tr.target is State.OPERATION_ENABLED and self.watchdog.tripped:
                self.watchdog.rearm()  # enabled again after a fault reset
                self.event("watchdog", "re-armed: the drive is enabled again")

    def _reject(self, kind: str, text: str) -> None:
        count_rejected(self.report.rejected_frames, kind, text, self.event)

    def on_frame(self, msg, now: float) -> None:
        self.report.frames_in += 1
        if self._unfinished is not None:  # a frame before the last SYNC's answer
            self._finish_sync()
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            kind = ("extended" if msg.is_extended_id else
                    "remote" if msg.is_remote_frame else "error")
            self._reject(kind, f"0x{msg.arbitration_id:X}")
            return
        try:
            if not self.devices.on_frame(msg.arbitration_id, bytes(msg.data), now):
                self._reject("unknown_id", f"0x{msg.arbitration_id:03X}")
        except FrameError as exc:
            self._reject("malformed", str(exc))
        if self.devices.event_driven:
            self.devices.send_event_tpdos(now)

    def on_rpdo(self, pdo, values) -> None:
        self.rpdo_fresh = True
        if pdo.synchronous:
            self._pending = (pdo, values)
        else:
            self._apply_rpdo(pdo, values)

    def _apply_rpdo(self, pdo, values) -> None:
        servo = self.servo
        for var, value in zip(pdo.variables, values):
            if var.index == 0x6040:
                new = value != self._last_controlword
                self._last_controlword = value
                was = servo.sm.state
                servo.controlword(value)
                # a master's stop sequence ends with Disable voltage to a switched-on drive:
                # the run is over (to a drive in FAULT it re-arms Fault reset: a recovery)
                if (self.exit_on_disable and self.started and new and was in SWITCHED_ON_STATES
                        and command_from_controlword(value) is Command.DISABLE_VOLTAGE):
                    self.ended = True
            elif var.index == 0x6071:
                servo.target_permille = value
            else:  # through the object's checks, as an SDO write would go
                try:
                    servo.write_object(var.index, var.sub, value)
                    servo.store(var.index, var.sub, value)
                except Exception as exc:  # noqa: BLE001 - an SdoAbortedError: refused
                    self._reject("rpdo_value", f"0x{var.index:04X} = {value}: {exc}")
                self.devices.dirty = True

    # -- the cycle ----------------------------------------------------------------------
    def on_sync(self, data: bytes, now: float) -> None:
        rep = self.report
        if len(data) > 1:
            raise FrameError(f"SYNC with {len(data)} data bytes (0 or 1)")
        counter = data[0] if data else None
        prev_wall = self.sync.last_wall
        verdict = self.sync.judge(counter, now, self.started and not self.over
                                  and not self.own_timer, self.rpdo_fresh)
        for kind, text in verdict.rejected:  # counted and recorded, never fatal
            rep.rejected_syncs += 1
            self.event(kind, text)
        if verdict.held:
            self.event("sync_held", verdict.held)
        if not verdict.slots:
            return
        rep.syncs += 1
        if self.devices.dirty:
            self.devices.rebuild()
        if self.own_timer:  # the own timer steps the crane; a SYNC gets the state reported
            self._apply_pending()
            self._report_state(*self.plant.outputs()[:2], counter)
            self._answer()
            if self.servo.force_enabled:  # enabled again after a fault reset
                self.own_timer = False
                self.event("own_timer", "SYNC back and the drive enabled: the own timer stops")
            return
        slots, on_time, dt = verdict.slots, True, 0.0
        if self.started and not self.over:
            if self.seq + slots >= self.n_cycles:
                self.over = True
                self.event("scenario_end", f"scenario over after {self.n_cycles} cycles: "
                                            "the crane stays where it is")
            else:
                if verdict.lost:
                    rep.lost_syncs += verdict.lost
                    self.event("sync_lost", f"{verdict.lost} SYNC slot(s) lost before "
                                             f"slot {self.seq + slots}")
                self.seq += slots
                dt = self.period * slots if self.mode == "lockstep" else now - prev_wall
                self._advance(dt)
                on_time = self.rpdo_fresh
                if not on_time and self.servo.force_enabled:
                    rep.deadline_misses += 1
                    self.event("deadline_miss", f"no RPDO before SYNC slot {self.seq}")
                if self.watchdog.on_sync(on_time or not self.servo.force_enabled):
                    self._trip()
        self._apply_pending()
        x, phi, x_dot, phi_dot = self.plant.outputs()
        self._put_into_effect(x_dot)
        self._report_state(x, phi, counter)
        self._unfinished = (x, phi, x_dot, phi_dot, dt, on_time, now)
        self._answer()
        if not self.defer_answers:
            self._finish_sync()

    def _finish_sync(self) -> None:
        """The end of step 4 of the last SYNC, once its TPDOs are out (or another frame came)."""
        x, phi, x_dot, phi_dot, dt, on_time, now = self._unfinished
        self._unfinished = None
        if not self.started and self.servo.force_enabled:
            self.started, self.seq, self.t = True, 0, 0.0  # time zero
            self.event("start", "enabled in cyclic synchronous torque: time zero")
        self._take_inputs()
        if self.started and not self.over and (dt > 0.0 or self.seq == 0):
            self._record(x, phi, x_dot, phi_dot, dt, on_time, now)

    def _answer(self) -> None:
        """The TPDOs of the SYNC just taken: at once, or, in ``run``, once no other frame is
        waiting (real time). A SYNC waiting behind this one means the master gave up on its
        TPDOs (it sends the next SYNC only then): answering both would hand it TPDOs of an old
        SYNC as fresh ones after a stall of the drive, so only the last one is answered. A
        drive that stays behind (frames always waiting) answers the last SYNC it took half a
        period after the first unanswered one. In lockstep every SYNC taken is answered (the
        master waits for it, which may be to a second source's that took the slot)."""
        if not self.defer_answers:
            self.devices.send_tpdos()
        elif not self.answer_due:
            self.answer_due = self.clock.now()

    def _send_answer(self) -> None:
        self.answer_due = 0.0
        self.devices.send_tpdos()
        if self._unfinished is not None:
            self._finish_sync()

    def _apply_pending(self) -> None:
        """A synchronous RPDO acts at the SYNC after it came."""
        if self._pending is not None:
            self._apply_rpdo(*self._pending)
            self._pending = None
        self.rpdo_fresh = False

    def _report_state(self, x: float, phi: float, counter: int | None) -> None:
        scaling = self.devices.scaling
        self.servo.position_increments = x / scaling.position_m_per_increment
        self.servo.torque_permille = self.applied / scaling.force_n_per_permille
        self.encoder.phi_rad = phi
        self.servo.sync_counter = self.encoder.sync_counter = counter or 0

    def _advance(self, dt: float) -> None:
        ex, ep, m = self.inputs
        self.plant.step(dt, self.applied, ex, ep, m)
        self.t = self.seq * self.period if self.mode == "lockstep" else self.t + dt

    def _put_into_effect(self, x_dot: float) -> None:
        servo = self.servo
        if servo.force_enabled:
            res = self.devices.scaling.force_n_per_permille
            limit = servo.max_permille
            pm = self._delay.push(servo.target_permille)
            self.applied = clip(pm * res, limit * res)  # as the MIL run: clip(quantised)
        else:
            self.applied = self._reaction_force(x_dot)
            self._delay.clear()  # enabled again: no target from before

    def _take_inputs(self) -> None:  # the disturbances and the payload until the next SYNC
        t = self.t
        self.inputs = (self.eta_x(t), self.eta_phi(t), self.sc.payload(t))

    def _reaction_force(self, x_dot: float) -> float:
        d = self.sc.drive
        if d.fault_reaction == "brake" and self.servo.sm.state in (
                State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE, State.FAULT):
            return clip(-d.brake_gain_n_s_per_m * x_dot, d.force_limit_n)
        return 0.0

    def _record(self, x, phi, x_dot, phi_dot, dt, on_time, now) -> None:
        ex, ep, m = self.inputs
        # DRIVE's column order
        row = (self.seq, self.t, x, phi, x_dot, phi_dot, self.applied, ex, ep, m,
               self.servo.sm.statusword, dt, on_time, self.own_timer, now)
        self.report.cycles += 1
        if self.recorder is not None:
            self.recorder.record(row)

    def _trip(self) -> None:
        self.report.watchdog_trips += 1
        self.event("watchdog", f"watchdog tripped: {self.watchdog.reason}; fault reaction "
                                f"{self.sc.drive.fault_reaction}")
        self.servo.fault(EMCY_COMMUNICATION, self.watchdog.reason)
        self.applied = self._reaction_force(self.plant.outputs()[2])

    def _own_tick(self, now: float) -> None:
        """No SYNC any more: the drive steps the crane on its own timer (nominal period)."""
        self.seq += 1
        self._advance(self.period)
        x, phi, x_dot, phi_dot = self.plant.outputs()
        self._put_into_effect(x_dot)
        self._take_inputs()
        self._record(x, phi, x_dot, phi_dot, self.period, False, now)

    # -- main loop --------------------------------------------------------------------------
    def _finished(self) -> bool:
        return (self.stop_event.is_set() or self.ended
                or (self.own_timer and self.t >= self.t_end - 1e-9))

    def _timeout(self, now: float, heartbeat_due: float) -> float:
        """How long to wait for the next frame before there is work without one."""
        if self.own_timer:
            due = self._next_own_tick
        elif self.started and not self.over:
            due = self.sync.last_wall + self.watchdog.sync_timeout_s
        else:
            due = now + 0.1
        return max(0.0, min(due, heartbeat_due) - now)

    def on_idle(self, now: float) -> None:
        """No frame came in time: run the own timer, or check the no-SYNC watchdog."""
        if self.own_timer:
            while now >= self._next_own_tick and self.t < self.t_end - 1e-9:
                self._own_tick(now)
                self._next_own_tick += self.period
            return
        if not self.started or self.over:
            return
        # armed only while a force may be applied (as a CiA 402 drive's communication
        # watchdog): the master's stop sequence disables the drive first
        if self.servo.force_enabled and self.watchdog.on_idle(now, self.sync.last_wall):
            self._trip()
        if self.watchdog.tripped or now - self.sync.last_wall >= self.watchdog.sync_timeout_s:
            self.own_timer = True
            self.sync.lost()
            self.event("own_timer", "SYNC lost: the drive runs the crane on its own timer")
            self._next_own_tick = self.sync.last_wall + self.period
            self.on_idle(now)

    def run(self, startup_timeout_s: float = 60.0) -> DriveReport:
        """Serves the bus until the master disables the drive after the run, the own timer
        reaches the scenario's end, or ``stop_event`` is set."""
        clock = self.clock
        started_wall = clock.now()
        self.devices.power_on()
        self.bus.own_ids = own = self.devices.own_ids
        self.defer_answers = self.mode == "realtime"
        with no_collection(), closing(self.plant):
            while not self._finished():
                if self.answer_due:  # the TPDOs wait only for what is queued already
                    if (msg := self.bus.recv(0.0)) is None:
                        self._send_answer()
                        continue
                else:
                    now = clock.now()
                    msg = self.bus.recv(self._timeout(now, self.devices.poll(now)))
                now = clock.now()
                if msg is not None:
                    self.on_frame(msg, now)
                    if self.devices.own_ids is not own:  # (rebuilt)
                        self.bus.own_ids = own = self.devices.own_ids
                    if self.answer_due and now - self.answer_due >= 0.5 * self.period:
                        self._send_answer()  # behind for long: the last SYNC's TPDOs now
                elif self.started:
                    self.on_idle(now)
                elif now - started_wall > startup_timeout_s:
                    self.event("timeout", f"no master started the drive in "
                                           f"{startup_timeout_s} s")
                    break
            if self.answer_due:
                self._send_answer()
            if self.stop_event.is_set() and self.servo.sm.state is State.OPERATION_ENABLED:
                self.servo.controlword(QUICK_STOP)  # stopped from outside: the drive stops
                self.event("stop", "stopped by a signal: quick stop")
        self.report.sdo_requests = sum(s.sdo_requests for s in self.devices.slaves)
        return self.report
