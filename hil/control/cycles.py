"""The control cycles of the controller node, from time zero on, each in three steps:

1. receive (``_receive_cycle``): wait for the tick, send its SYNC, take its TPDOs
   (``_receive``) into the node's ``Exchange``;
2. decide (``_decide``): count what is missing or stale, let the supervisor judge the drive,
   run the law (or hold its last command), let it judge the force the drive applies, send
   the RPDO;
3. record (``_record``): the row, to the recorder.

A mixin of ``ControllerNode`` (``hil.control.node``), which holds the state these steps
read and write (``x``, ``window``, ``link``, ``law``, ...): the node's life (bring-up,
enable, stop) is there, its 1 kHz path here. The steps hand their results on through
``x``'s slots, not through returned tuples: nothing is allocated per cycle for that.
"""

from __future__ import annotations

import math
from time import perf_counter

from hil.canopen.cia402 import ENABLE_OPERATION
from hil.control.link import drain
from hil.control.state import Phase
from hil.control.timing import LOCKSTEP_LOST_S  # noqa: F401 - the default of window.lost_s
from hil.cycle import CycleTimer
from hil.errors import FrameError, StopRun

NAN = math.nan
NO_INTERNALS = (NAN,) * 6  # the law's internals of a cycle it did not step


class ControlCycles:
    """The control cycles of ``ControllerNode``: receive, decide, record."""

    def _cycles(self, timer: CycleTimer) -> bool:
        """The control cycles from time zero (the SYNC that found the drive enabled is cycle
        0); False when a stop was requested before the last one."""
        x, w, n_cycles, stopping = self.x, self.window, self.sc.n_cycles, \
            self.stop_requested.is_set
        receive, decide, record = self._receive_cycle, self._decide, self._record
        w.t0, w.k0, x.lateness_s = timer.t0, x.tick, 0.0
        w.end_tick = x.tick + n_cycles  # no SYNC from this tick on
        x.got_pos = x.got_ang = True  # (the values enable() received)
        x.stale = x.late = 0
        x.u_n = 0.0
        skipped0 = timer.skipped
        self.phases.enter(Phase.RUNNING)
        if self.on_start is not None:
            self.on_start()
        k = 0
        while k < n_cycles:
            if stopping():
                self.event("stop", f"stop requested at t = {k * w.period_s:.3f} s")
                return False
            if k:  # cycle 0 is the SYNC that found the drive enabled
                k = receive(timer, k, skipped0, n_cycles)
                if k >= n_cycles:
                    break
            decide(k)
            record(k)
            k += 1
        return True

    def _receive_cycle(self, timer: CycleTimer, k: int, skipped0: int, n_cycles: int) -> int:
        """Receive step: waits for the next tick, sends its SYNC and takes its TPDOs into
        ``x``. Returns that tick's cycle number, past ``k`` when ticks were skipped (real
        time, the timer more than a period behind): no SYNC then, and the law holds over
        them; a cycle past the last one sends nothing."""
        x, w, link = self.x, self.window, self.link
        if w.realtime:  # the SYNC goes from inside the timer, at the tick: _sync_at_tick
            self._wait_tick(timer, self._sync_at_tick)
        else:  # (no call per cycle for it)
            x.tick += 1
        k_now = x.tick - w.k0
        # ticks with no SYNC, of the scenario's: a stall in the last cycle skips ticks past
        # its end too, and they are no cycles (cycles + skipped read 5002 of 5000)
        self.report.skipped_ticks = timer.skipped - skipped0 - max(0, k_now - n_cycles)
        if k_now >= n_cycles:
            return k_now
        if k_now > k:  # no sample at the ticks skipped either
            self.law.hold(k_now - k)
        data, counter = link.syncs[x.tick % link.slots]
        if w.realtime:  # sent: no answer to it is older than now (a hop takes >= 20 us)
            drained, sent_wall = 0, w.wall()
        else:
            drained = self._drain() if w.drains else 0
            x.t_sync = self._send(0x080, data)
            sent_wall = 0.0  # (lockstep: no frame's timestamp is judged)
        self._receive(counter, sent_wall)
        x.stale += drained
        x.t_rx = self.clock.now()
        return k_now

    def _decide(self, k: int) -> None:
        """Decide step of cycle ``k``: counts what is missing or stale, lets the supervisor
        judge the drive, runs the law and sends the RPDO. On a missing sample the last
        command again and the law not stepped; while the drive is down (recovering) no force
        and the controlword that brings it back."""
        x, rep, law, sup = self.x, self.report, self.law, self.supervisor
        self.t = t = k * self.window.period_s
        x.missing = missing = (not x.got_pos) + (not x.got_ang)
        if missing:
            rep.missing_tpdos += missing
            self.event("missing", f"SYNC {k}: {missing} TPDO(s) not received in time")
        if x.stale:
            rep.stale_frames += x.stale
            rep.late_tpdos += x.late
            self.event("stale", f"SYNC {k}: {x.stale} stale TPDO(s)")
        recovering = sup.cycle(k, x.got_pos, x.statusword)
        x.ref = x_d, x_d_dot, x_d_ddot = self.sc.reference(t)
        c0, link = perf_counter(), self.link
        if recovering is None:
            if sup.resumed:
                law.reset_estimates()  # no velocity from the gap
            if missing:  # no sample: the last command again, the law not stepped
                law.hold()
                x.internals = NO_INTERNALS
            else:
                x.u_n = law.step(x.x_m, x.phi_m, x_d, x_d_dot, x_d_ddot)
                s = law.last
                x.internals = (s.sigma, s.sigma_dot, s.x_dot, s.phi_dot, s.w_n, s.switching_n)
            # the command goes into its frame at once: the supervisor's judgement of the
            # applied force against it reads it, the RPDO carries it (docs/design.md: the
            # force path)
            data = link.rpdo_data(ENABLE_OPERATION, x.u_n)
            sup.applied(k, x.applied_n, x.u_n)
        else:  # the drive is down: no force, the controlword that brings it back
            x.u_n, x.internals = 0.0, NO_INTERNALS
            data = link.rpdo_data(recovering, 0.0)
        x.compute_s = perf_counter() - c0
        x.t_tx = self._send(link.rpdo_id, data)
        if x.t_tx >= self.beat.due:  # the master's heartbeat, in the cycle's slack
            self._beat(x.t_tx)

    def _send(self, cob_id: int, data: bytes) -> float:
        """A frame of the master's; returns when it was sent. Lockstep: the RPDO goes with
        the next frame, the next SYNC (the drive acts on it only then), in one system call:
        the drive wakes once for both (``hil.bus.base``: ``more``)."""
        more = not self.window.realtime and self.link is not None and cob_id == self.link.rpdo_id
        self._send_frame(cob_id, data, more)
        return self.clock.now()

    def _record(self, k: int) -> None:
        """Record step of cycle ``k``: the row, in CONTROLLER's column order then the law's
        adaptive parameters."""
        x, w = self.x, self.window
        missing = x.missing
        slack = (w.t0 + (w.k0 + k + 1) * w.period_s - x.t_tx) if w.realtime else NAN
        row = (k, self.t, x.x_m, x.phi_m, *x.ref, x.u_n, *x.internals, x.statusword,
               x.lateness_s * 1e6, x.sent_late_s * 1e6,
               (x.t_rx - x.t_sync) * 1e6 if not missing else NAN,
               x.compute_s * 1e6, slack * 1e6, x.stale, missing, x.t_sync,
               *self.law.adaptive_values())
        self.report.cycles += 1
        if self.recorder is not None:
            self.recorder.record(row)
        if self.progress is not None and k % 250 == 0:
            self.progress(k, self.sc.n_cycles)

    def _receive(self, counter: int, sent_wall: float = 0.0) -> None:
        """The TPDOs of the SYNC just sent, until both came or ``x.deadline`` (lockstep: None,
        ``master.lockstep_rx_timeout_s`` of wall time; ``StopRun`` node_lost once no TPDO came
        for ``window.lost_s``); other frames go to the heartbeat/EMCY consumer. Sets
        ``x.got_pos``, ``x.got_ang``, ``x.stale``, ``x.late`` and the values received.

        Stale is a TPDO that does not answer this SYNC: its SYNC counter echo (0x2000)
        differs, or (real time) it was received before the SYNC was sent (``sent_wall``, on
        the clock of the frames' receive timestamps): a late answer to an earlier SYNC, which
        came after that cycle's deadline. Without this check such a TPDO would pass for this
        cycle's, and the loop would run one cycle behind from then on, unnoticed. How many of
        the stale ones were late: ``x.late``. Each frame from ``_frame``: polled for first."""
        x, link, watch, frame, now_fn = self.x, self.link, self.watch, self._frame, \
            self.clock.now
        tpdo_id, enc_id, deadline = link.tpdo_id, link.enc_id, x.deadline
        got_pos = got_ang = False
        stale = late = 0
        w = self.window  # lockstep: a frame fault's wait, else as long as for a lost node
        w.poll_end = (now := now_fn()) + w.poll_s  # (real time: master.rx_poll_s; else 0)
        limit = now + (w.lockstep_timeout_s or w.lost_s) if deadline is None else deadline
        while not (got_pos and got_ang):
            msg = frame(limit)
            if msg is None:
                if deadline is None and now_fn() - x.heard >= w.lost_s:
                    raise StopRun("node_lost", f"no TPDO from the plant for "
                                               f"{now_fn() - x.heard:.1f} s (SYNC tick "
                                               f"{x.tick}, lockstep; {w.lost_why})")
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
                    sw, pos, applied, fresh = link.drive_values(bytes(msg.data), counter)
                    if fresh:
                        got_pos, x.x_m, x.statusword, x.applied_n = True, pos, sw, applied
                    else:
                        stale += 1
                elif mid == enc_id:
                    phi, fresh = link.angle(bytes(msg.data), counter)
                    if fresh:
                        got_ang, x.phi_m = True, phi
                    else:
                        stale += 1
                else:
                    self._other(msg)
            except FrameError as exc:
                self._reject("malformed", str(exc))
            if deadline is not None and now_fn() >= deadline:
                break
        if got_pos or got_ang:
            x.heard = now_fn()
        watch.check(now_fn())
        if not got_pos:
            x.applied_n = NAN  # nothing reported this cycle: not judged
        x.got_pos, x.got_ang, x.stale, x.late = got_pos, got_ang, stale, late

    def _frame(self, limit: float):
        """The next frame before ``limit``, or None: polled for until ``window.poll_end`` (the
        answer to a SYNC usually comes by then, and a sleeper's wake-up would add tens of
        microseconds to the round trip: ``docs/design.md``, "Polling for the next frame"),
        then waited for in the receive (one that came in a stall: at once)."""
        w, recv, now_fn = self.window, self.bus.recv, self.clock.now
        while True:
            now = now_fn()
            remaining = limit - now
            if now >= w.poll_end or remaining <= 0:
                return recv(remaining if remaining > 0 else 0.0)
            msg = recv(0.0)
            if msg is not None:
                return msg
            if now_fn() == now:  # a clock that does not move (a test's) times no poll
                w.poll_end = now

    def _other(self, msg) -> None:
        """A frame that is no TPDO of the plant's: a heartbeat or an EMCY, else rejected (a
        malformed one too: ``_drain`` hands frames here outside ``_receive``'s guard)."""
        mid = msg.arbitration_id
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            self._reject("extended" if msg.is_extended_id else "remote"
                         if msg.is_remote_frame else "error", f"0x{mid:X}")
            return
        try:
            if not self.watch.on_frame(mid, bytes(msg.data), self.clock.now()):
                self._reject("unknown_id", f"0x{mid:03X}")
        except FrameError as exc:
            self._reject("malformed", str(exc))

    def _drain(self) -> int:
        """Lockstep with frame faults, before a SYNC: what came after the last receive gave
        up. A TPDO then is of an earlier SYNC (later than ``master.lockstep_rx_timeout_s``, or
        a duplicate): dropped, so that it is not taken for the next SYNC's, and counted stale.
        (Without frame faults a TPDO waiting then can only be the drive's answer to a second
        source's SYNC that came with the master's next counter: the answer to its slot.)"""
        return drain(self.bus, self.link, self._other, self._reject)
