"""The controller node: the drive's CANopen master, running the AFSMC (or SMC) law.

Start-up: it brings the drive to operation-enabled through the CiA 402 controlword sequence,
checking the statusword of each reply. Then, every cycle k:

1. wait for tick k (real-time: t0 + k * period; lockstep: at once) and send SYNC k;
2. read both TPDOs of SYNC k (drive: statusword, position; encoder: angle); a TPDO whose
   SYNC counter does not match is stale and counted; in real-time mode it waits only until
   ``rx_deadline_fraction`` of the period, then computes with the last values it has;
3. run the law on the received position and angle (it estimates the velocities) and send
   the RPDO with the target force before the next SYNC.

On stop it puts the drive into quick stop, then disables it. The law itself is the pure
``controller`` package; this module only wraps it with the bus and the clock.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from controller import make_law
from hil.bus.codec import FrameCodec
from hil.config.scenario import Scenario
from hil.cycle import CycleTimer, MonotonicClock
from hil.errors import NodeError
from hil.nodes.cia402 import (DISABLE_VOLTAGE, ENABLE_OPERATION, QUICK_STOP, State,
                              next_controlword_towards_operation_enabled,
                              state_from_statusword)
from hil.rundir.schema import CONTROLLER


@dataclass
class ControllerReport:
    rows: list = field(default_factory=list)    # tuples in the column order of self.schema
    events: list = field(default_factory=list)  # (wall, t, kind, text)
    stale_frames: int = 0
    missing_tpdos: int = 0
    skipped_ticks: int = 0


class ControllerNode:
    """The controller on one bus; ``run()`` brings the drive up, runs the scenario, stops it.

    ``law``: the control law (default: the one ``scenario.controller`` names); ``recorder``:
    a ``hil.recording.recorder.Recorder`` of ``self.schema`` rows, or None.
    """

    role = "controller"

    def __init__(self, scenario: Scenario, codec: FrameCodec, bus, mode: str, clock=None,
                 progress: Callable[[int, int], None] | None = None,
                 rx_deadline_fraction: float = 0.6, reply_timeout_s: float = 0.25,
                 law=None, recorder=None):
        self.sc = scenario
        self.mode = mode
        self.bus = bus
        self.clock = clock if clock is not None else MonotonicClock()
        self.progress = progress
        self.period = scenario.controller.period_s
        self.n_cycles = int(round(scenario.run.duration_s / self.period))
        self.rx_deadline = rx_deadline_fraction * self.period
        self.reply_timeout_s = reply_timeout_s
        self.law = law if law is not None else make_law(scenario.controller)
        # the law's adaptive parameters follow the fixed columns
        self.schema = CONTROLLER.extended(self.law.adaptive_names)
        self.m_sync = codec.message("SYNC")
        # a command beyond the frame's +-2.1 MN saturates (the drive clips far below that)
        self.m_rpdo = codec.message("DRIVE_RPDO1", saturate=["target_force"])
        self.m_tpdo = codec.message("DRIVE_TPDO1")
        self.m_enc = codec.message("ENCODER_TPDO1")
        self.m_emcy = codec.message("DRIVE_EMCY")
        self.own_ids = frozenset({self.m_sync.frame_id, self.m_rpdo.frame_id})
        self.report = ControllerReport()
        self.statusword = 0
        self.t = 0.0
        self.recorder = recorder

    def _send(self, message, *values) -> float:
        self.bus.send(can.Message(arbitration_id=message.frame_id, data=message.encode(*values),
                                  is_extended_id=False))
        return self.clock.now()

    def _event(self, kind: str, text: str) -> None:
        self.report.events.append((self.clock.now(), self.t, kind, text))
        if self.recorder is not None:
            self.recorder.event(self.t, int(round(self.t / self.period)), kind, text)

    # -- state machine of the drive, seen from the master -------------------------------
    def _command(self, controlword: int) -> State | None:
        """Sends a controlword (target force 0) and returns the state the drive replies with."""
        self._send(self.m_rpdo, controlword, 0.0, 0)
        deadline = self.clock.now() + self.reply_timeout_s
        tpdo_id = self.m_tpdo.frame_id
        while (remaining := deadline - self.clock.now()) > 0:
            msg = self.bus.recv(remaining)
            if msg is not None and msg.arbitration_id == tpdo_id:
                self.statusword = self.m_tpdo.decode(bytes(msg.data))[0]
                return state_from_statusword(self.statusword)
            self._maybe_emcy(msg)
        return None

    def bring_up(self, timeout_s: float = 20.0) -> None:
        """Controlword sequence to operation-enabled (with fault reset if needed)."""
        deadline = self.clock.now() + timeout_s
        state = None
        controlword = DISABLE_VOLTAGE  # a harmless first command that asks for the state
        while self.clock.now() < deadline:
            state = self._command(controlword)
            if state is None:
                continue  # drive not up yet: ask again
            self._event("state", f"drive reports {state.name} (statusword 0x{self.statusword:04x})")
            if state is State.OPERATION_ENABLED:
                return
            controlword = next_controlword_towards_operation_enabled(state, controlword)
        raise NodeError(f"the drive did not reach OPERATION_ENABLED within {timeout_s} s "
                          f"(last state: {state.name if state else 'no reply'})")

    def shut_down(self) -> None:
        """Quick stop, then disable voltage; a drive that no longer answers is recorded."""
        for controlword, wanted in ((QUICK_STOP, State.QUICK_STOP_ACTIVE),
                                    (DISABLE_VOLTAGE, State.SWITCH_ON_DISABLED)):
            for _ in range(3):
                state = self._command(controlword)
                if state is not None:
                    self._event("state", f"stop: drive reports {state.name}")
                if state in (wanted, State.SWITCH_ON_DISABLED, State.FAULT):
                    break
            else:
                self._event("stop", f"drive did not confirm {wanted.name}")

    def _maybe_emcy(self, msg) -> None:
        if msg is not None and msg.arbitration_id == self.m_emcy.frame_id:
            code, register, counter = self.m_emcy.decode(bytes(msg.data))
            self._event("emcy", f"EMCY 0x{code:04x} (error register 0x{register:02x}) "
                                f"at SYNC {counter}")

    # -- the cycle ------------------------------------------------------------------------
    def run(self) -> ControllerReport:
        rep = self.report
        self.bring_up()
        realtime = self.mode == "realtime"
        timer = CycleTimer(self.period, self.clock)
        law, ref, period = self.law, self.sc.reference, self.period
        m_sync, m_rpdo, m_tpdo, m_enc = self.m_sync, self.m_rpdo, self.m_tpdo, self.m_enc
        tpdo_id, enc_id = m_tpdo.frame_id, m_enc.frame_id
        recv, now_fn = self.bus.recv, self.clock.now
        recorder = self.recorder
        x_m = phi_m = 0.0
        enabled_sw = last_sw = self.statusword  # as bring_up left it: operation enabled
        gc.collect()
        gc.freeze()
        gc.disable()
        while self.bus.recv(0.0) is not None:  # replies of the start-up, not of any SYNC
            pass
        try:
            timer.start()
            k = 0
            while k < self.n_cycles:
                if realtime:
                    tick = timer.wait()
                    k, lateness = tick.index, tick.lateness_s
                    if k >= self.n_cycles:
                        break
                    rx_deadline = tick.due + self.rx_deadline
                else:
                    lateness = 0.0
                    rx_deadline = None
                counter = k % 256
                t_sync = self._send(m_sync, counter)
                self.t = t = k * period
                got_pos = got_ang = False
                stale = 0
                while not (got_pos and got_ang):
                    timeout = 1.0 if rx_deadline is None else rx_deadline - now_fn()
                    if timeout <= 0:
                        break
                    msg = recv(timeout)
                    if msg is None:
                        if rx_deadline is None:
                            raise NodeError(f"no TPDO from the drive for SYNC {k} within 1 s")
                        break
                    mid = msg.arbitration_id
                    if mid == tpdo_id:
                        sw, pos, _, c = m_tpdo.decode(bytes(msg.data))
                        if c == counter % 16:
                            got_pos, x_m, self.statusword = True, pos, sw
                        else:
                            stale += 1
                    elif mid == enc_id:
                        ang, c = m_enc.decode(bytes(msg.data))
                        if c == counter:
                            got_ang, phi_m = True, ang
                        else:
                            stale += 1
                    else:
                        self._maybe_emcy(msg)
                t_rx = now_fn()
                if got_pos and self.statusword != enabled_sw and self.statusword != last_sw:
                    self._event("drive_state", "drive left OPERATION_ENABLED: now "
                                f"{state_from_statusword(self.statusword).name}")
                last_sw = self.statusword if got_pos else last_sw
                missing = (not got_pos) + (not got_ang)
                if missing:
                    rep.missing_tpdos += missing
                    self._event("missing", f"SYNC {k}: {missing} TPDO(s) not received in time")
                if stale:
                    rep.stale_frames += stale
                    self._event("stale", f"SYNC {k}: {stale} stale TPDO(s)")
                x_d, x_d_dot, x_d_ddot = ref(t)
                c0 = time.perf_counter()
                u = law.step(x_m, phi_m, x_d, x_d_dot, x_d_ddot)
                compute = time.perf_counter() - c0
                t_tx = self._send(m_rpdo, ENABLE_OPERATION, u, counter)
                slack = (timer.t0 + (k + 1) * period - t_tx) if realtime else float("nan")
                s = law.last
                # CONTROLLER's column order, then the law's adaptive parameters
                row = (k, t, x_m, phi_m, x_d, x_d_dot, x_d_ddot, u, s.sigma, s.sigma_dot,
                       s.x_dot, s.phi_dot, s.w_n, s.switching_n, self.statusword,
                       lateness * 1e6, (t_rx - t_sync) * 1e6 if not missing else float("nan"),
                       compute * 1e6, slack * 1e6, stale, missing, t_sync,
                       *law.adaptive_values())
                rep.rows.append(row)
                if recorder is not None:
                    recorder.record(row)
                if self.progress is not None and k % 250 == 0:
                    self.progress(k, self.n_cycles)
                k += 1
            rep.skipped_ticks = self.n_cycles - len(rep.rows)  # ticks of the run with no SYNC
        finally:
            gc.enable()
            gc.unfreeze()
        if self.progress is not None:
            self.progress(self.n_cycles, self.n_cycles)
        self.shut_down()
        return rep
