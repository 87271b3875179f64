"""The simulated servo drive and rope-angle encoder: the plant FMU behind a CAN interface.

It behaves like a CiA 402 drive in a cyclic synchronous mode. On SYNC k:

1. advance the FMU to SYNC k's time, with the force in effect since SYNC k-1;
2. send both TPDOs (drive: statusword, position, force actual; encoder: angle) with the state
   at SYNC k;
3. put into effect, until SYNC k+1, the last valid target force received (the one the master
   computed for SYNC k-1), clipped to the force limit, if the drive is operation-enabled.

A command computed from the state at SYNC k therefore acts from SYNC k+1 on: one cycle of
delay, as the MIL run models it. Time zero is the first SYNC. In ``lockstep`` mode each SYNC
advances the plant by the nominal period; in ``realtime`` mode by the wall-clock time since
the previous SYNC, so a late SYNC hurts the loop as it would on hardware.

Between SYNCs the drive answers each RPDO that changes its CiA 402 state with an
event-driven TPDO1 (how a master brings it up and down). The watchdog (no SYNC, or no RPDO in
time, for N cycles) starts the fault reaction and the drive sends an EMCY; if SYNCs have
stopped, the drive keeps the crane running on its own timer to the end of the scenario, so
the motion after the fault is still recorded.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import can

from hil.bus.codec import FrameCodec
from hil.config.scenario import Scenario
from hil.cycle import MonotonicClock
from hil.errors import FrameError
from hil.nodes.cia402 import Cia402, Command, State, command_from_controlword
from hil.nodes.watchdog import Watchdog
from hil.plant.disturbance import DisturbanceSignal
from hil.plant.effects import clip
from hil.plant.fmu import CranePlant
from hil.rundir.schema import DRIVE

EMCY_COMMUNICATION = 0x8130  # CiA 301: life guard / heartbeat error
EMCY_ERROR_REGISTER_COMMUNICATION = 0x11


@dataclass
class DriveReport:
    rows: list = field(default_factory=list)    # tuples in the column order of DRIVE
    events: list = field(default_factory=list)  # (wall, t, kind, text)
    deadline_misses: int = 0
    watchdog_trips: int = 0
    syncs: int = 0
    frames_in: int = 0
    decode_errors: int = 0


class DriveNode:
    """One drive on one bus. ``run()`` returns when the run is over (see ``_finished``)."""

    role = "drive"

    def __init__(self, scenario: Scenario, fmu_path, codec: FrameCodec, bus, mode: str,
                 clock=None, exit_on_disable: bool = True, recorder=None):
        """``recorder``: a ``hil.recording.recorder.Recorder`` of DRIVE rows, or None."""
        self.sc = scenario
        self.schema = DRIVE
        self.mode = mode
        self.bus = bus
        self.clock = clock if clock is not None else MonotonicClock()
        self.exit_on_disable = exit_on_disable
        d = scenario.drive
        self.period = scenario.controller.period_s
        self.n_cycles = int(round(scenario.run.duration_s / self.period))
        self.t_end = (self.n_cycles - 1) * self.period
        self.plant = CranePlant(fmu_path, scenario.plant.fmu_start_values(),
                                scenario.payload(0.0))
        self.eta_x = DisturbanceSignal(scenario.disturbance.eta_x, self.period,
                                       scenario.run.duration_s)
        self.eta_phi = DisturbanceSignal(scenario.disturbance.eta_phi, self.period,
                                         scenario.run.duration_s)
        self.sm = Cia402()
        sync_timeout = (d.lockstep_sync_timeout_s if mode == "lockstep"
                        else d.watchdog_cycles * self.period)
        self.watchdog = Watchdog(d.watchdog_cycles, sync_timeout)
        self.m_sync = codec.message("SYNC")
        self.m_rpdo = codec.message("DRIVE_RPDO1")
        # force actual is 12 bit (+-512 N): it saturates, as a drive's monitor value does
        self.m_tpdo = codec.message("DRIVE_TPDO1", saturate=["force_actual"])
        self.m_enc = codec.message("ENCODER_TPDO1")
        self.m_emcy = codec.message("DRIVE_EMCY")
        self.own_ids = frozenset({self.m_tpdo.frame_id, self.m_enc.frame_id,
                                  self.m_emcy.frame_id})
        self.report = DriveReport()
        self.recorder = recorder
        self.stop_event = threading.Event()
        # cyclic state
        self.started = False
        self.ended = False
        self.own_timer = False
        self.seq = -1
        self.counter = 0
        self.t = 0.0
        self.last_sync_wall = 0.0
        self.target_force = 0.0  # last valid target received
        self.rpdo_counter: int | None = None  # SYNC counter of the last RPDO received
        self.rpdo_fresh = False  # an RPDO arrived since the last SYNC
        self._last_controlword: int | None = None
        self.applied = 0.0
        self.inputs = (0.0, 0.0, scenario.payload(0.0))
        self._next_own_tick = math.inf

    # -- frames -----------------------------------------------------------------------
    def _send(self, message, *values) -> None:
        self.bus.send(can.Message(arbitration_id=message.frame_id, data=message.encode(*values),
                                  is_extended_id=False))

    def _send_tpdo1(self, x: float) -> None:
        self._send(self.m_tpdo, self.sm.statusword, x, self.applied, self.counter % 16)

    def _send_tpdos(self, x: float, phi: float) -> None:
        self._send_tpdo1(x)
        self._send(self.m_enc, phi, self.counter)

    def _event(self, kind: str, text: str) -> None:
        self.report.events.append((self.clock.now(), self.t, kind, text))
        if self.recorder is not None:
            self.recorder.event(self.t, max(self.seq, 0), kind, text)

    def _transitions(self, transitions) -> None:
        for tr in transitions:
            self._event("state", f"transition {tr.number}: {tr.source.name} -> {tr.target.name}")

    # -- the cycle ----------------------------------------------------------------------
    def on_rpdo(self, data: bytes) -> None:
        controlword, target, counter = self.m_rpdo.decode(data)
        before = self.sm.state
        new_command = controlword != self._last_controlword
        self._last_controlword = controlword
        self._transitions(self.sm.apply_controlword(controlword))
        self.target_force = target
        self.rpdo_counter = counter
        self.rpdo_fresh = True
        if self.sm.state is not before or new_command or not self.started:
            # event-driven TPDO1: on a state change or a new command (so a master always
            # learns the state it asked about, also of a faulted drive), and as the reply to
            # every command before the cyclic phase (how the master reads it at start-up)
            if not self.sm.force_enabled:
                self.applied = self._reaction_force()
            self._send_tpdo1(self.plant.outputs()[0])  # the encoder only answers SYNCs
        # the master's stop sequence ends with Disable voltage: the run is over
        if (self.exit_on_disable and self.started and new_command
                and command_from_controlword(controlword) is Command.DISABLE_VOLTAGE):
            self.ended = True

    def on_sync(self, counter: int, now: float) -> None:
        rep = self.report
        rep.syncs += 1
        if not self.started:
            self.started = True
            self.seq = 0
            on_time = True
            dt = 0.0
        else:
            self.seq += (counter - self.counter) % 256  # a lost SYNC still counts its slot
            dt = self.period if self.mode == "lockstep" else now - self.last_sync_wall
            self._advance(dt)
            expected = (self.counter) % 256  # the RPDO for the previous SYNC
            on_time = self.rpdo_fresh and self.rpdo_counter == expected
            if not on_time and self.sm.force_enabled:
                rep.deadline_misses += 1
                self._event("deadline_miss", f"no RPDO for SYNC {expected} before SYNC "
                                             f"{counter} (last had {self.rpdo_counter})")
            if self.watchdog.on_sync(on_time or not self.sm.force_enabled):
                self._trip()
        self.counter = counter
        self.rpdo_fresh = False
        self.last_sync_wall = now
        x, phi, x_dot, phi_dot = self.plant.outputs()
        self._send_tpdos(x, phi)
        self._put_into_effect(x_dot)
        self._record(x, phi, x_dot, phi_dot, dt, on_time, now)

    def _advance(self, dt: float) -> None:
        ex, ep, m = self.inputs
        self.plant.step(dt, self.applied, ex, ep, m)
        self.t = self.seq * self.period if self.mode == "lockstep" else self.t + dt

    def _put_into_effect(self, x_dot: float) -> None:
        if self.sm.force_enabled:
            self.applied = clip(self.target_force, self.sc.drive.force_limit_n)
        else:
            self.applied = self._reaction_force(x_dot)
        t = self.t
        self.inputs = (self.eta_x(t), self.eta_phi(t), self.sc.payload(t))

    def _reaction_force(self, x_dot: float | None = None) -> float:
        d = self.sc.drive
        if d.fault_reaction == "brake" and self.sm.state in (State.QUICK_STOP_ACTIVE,
                                                              State.FAULT_REACTION_ACTIVE,
                                                              State.FAULT):
            if x_dot is None:
                x_dot = self.plant.outputs()[2]
            return clip(-d.brake_gain_n_s_per_m * x_dot, d.force_limit_n)
        return 0.0

    def _record(self, x, phi, x_dot, phi_dot, dt, on_time, now) -> None:
        ex, ep, m = self.inputs
        # DRIVE's column order
        row = (self.seq, self.t, x, phi, x_dot, phi_dot, self.applied, ex, ep, m,
               self.sm.statusword, dt, on_time, self.own_timer, now)
        self.report.rows.append(row)
        if self.recorder is not None:
            self.recorder.record(row)

    def _trip(self) -> None:
        self.report.watchdog_trips += 1
        self._event("watchdog", f"watchdog tripped: {self.watchdog.reason}; fault reaction "
                                f"{self.sc.drive.fault_reaction}")
        self._transitions(self.sm.fault(self.watchdog.reason))
        self._transitions(self.sm.fault_reaction_done())
        self.applied = self._reaction_force()
        self._send(self.m_emcy, EMCY_COMMUNICATION, EMCY_ERROR_REGISTER_COMMUNICATION,
                   self.counter)

    def _own_tick(self, now: float) -> None:
        """No SYNC any more: the drive steps the crane on its own timer (nominal period)."""
        self.seq += 1
        self._advance(self.period)
        x, phi, x_dot, phi_dot = self.plant.outputs()
        self._put_into_effect(x_dot)
        self._record(x, phi, x_dot, phi_dot, self.period, False, now)

    # -- main loop --------------------------------------------------------------------------
    def _finished(self) -> bool:
        return (self.stop_event.is_set() or self.ended
                or (self.own_timer and self.t >= self.t_end - 1e-9))

    def _timeout(self, now: float) -> float:
        """How long to wait for the next frame before ``on_idle`` has work to do."""
        if self.own_timer:
            return max(0.0, self._next_own_tick - now)
        if self.started:
            return max(0.0, self.last_sync_wall + self.watchdog.sync_timeout_s - now)
        return 0.1

    def on_idle(self, now: float) -> None:
        """No frame came in time: run the own timer, or check the no-SYNC watchdog."""
        if self.own_timer:
            while now >= self._next_own_tick and self.t < self.t_end - 1e-9:
                self._own_tick(now)
                self._next_own_tick += self.period
            return
        if not self.started:
            return
        # armed only while a force may be applied (as a CiA 402 drive's communication
        # watchdog): the master's stop sequence sends no SYNC
        if self.sm.force_enabled and self.watchdog.on_idle(now, self.last_sync_wall):
            self._trip()
        if self.watchdog.tripped:
            self.own_timer = True
            self._event("own_timer", "SYNC lost: the drive runs the crane on its own timer")
            self._next_own_tick = self.last_sync_wall + self.period
            self.on_idle(now)

    def on_frame(self, msg, now: float) -> None:
        self.report.frames_in += 1
        try:
            if msg.arbitration_id == self.m_sync.frame_id:
                counter = self.m_sync.decode(msg.data)[0]
                if not self.own_timer:
                    self.on_sync(counter, now)
                else:  # the own timer steps the crane; a SYNC still gets the state reported
                    self.counter = counter
                    x, phi, _, _ = self.plant.outputs()
                    self._send_tpdos(x, phi)
            elif msg.arbitration_id == self.m_rpdo.frame_id:
                self.on_rpdo(msg.data)
        except FrameError as exc:  # a malformed frame is counted, not fatal
            self.report.decode_errors += 1
            self._event("frame_error", str(exc))

    def run(self, startup_timeout_s: float = 60.0) -> DriveReport:
        """Serves the bus until the master disables the drive after the run, the own timer
        reaches the scenario's end, or ``stop_event`` is set."""
        clock = self.clock
        started_wall = clock.now()
        try:
            while not self._finished():
                msg = self.bus.recv(self._timeout(clock.now()))
                now = clock.now()
                if msg is not None:
                    self.on_frame(msg, now)
                elif self.started:
                    self.on_idle(now)
                elif now - started_wall > startup_timeout_s:
                    self._event("timeout", f"no master on the bus for {startup_timeout_s} s")
                    break
        finally:
            self.plant.close()
        return self.report
