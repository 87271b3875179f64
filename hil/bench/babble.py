"""Benchmark rows ``babbler`` (section ``faults``): the rate a babbling node keeps in wall
time, as frames sent / frames due in its window, on the virtual bus.

A babble fault babbles on wall time while a lockstep run goes at the machine's speed, so the
tests judge what a babble did against the frames it actually sent (tests/test_outcomes.py,
tests/test_faults_bus.py); whether the babbler kept its rate is this figure. The rates are the
tests': 400 Hz and 1 kHz (test_faults_bus), 5 kHz (the flood of test_outcomes, 2.5 + 2 x 1.25
kHz, here one babbler). ``span_s``: first to last frame received, against ``window_s``.
"""

from __future__ import annotations

import os
import threading
import time

from hil.bus.babble import Babbler
from hil.bus.transport import BusConfig, open_bus
from hil.config.faults import Babble

RATES_HZ = (400.0, 1000.0, 5000.0)
QUIET_S = 0.2  # no frame for this long once the babbler has ended: all are in


def babbler_row(rate_hz: float, window_s: float, channel: str) -> dict:
    """One babbler of ``rate_hz`` for ``window_s`` [s] of wall time, its frames received on a
    second bus of the channel."""
    cfg = BusConfig(interface="virtual", channel=channel)
    with open_bus(cfg) as own, open_bus(cfg) as victim:
        babbler = Babbler(own, Babble(id=0x000, rate_hz=rate_hz, dlc=8, end_s=window_s))
        thread = threading.Thread(target=babbler.run, daemon=True, name="babbler")
        thread.start()
        stamps, deadline = [], time.monotonic() + window_s + 10.0
        while time.monotonic() < deadline:
            msg = victim.recv(QUIET_S)
            if msg is None and not thread.is_alive():
                break
            if msg is not None:
                stamps.append(msg.timestamp)
        babbler.stop()
        thread.join()
        sent = babbler.sent
    due = round(rate_hz * window_s)
    return {"rate_hz": rate_hz, "window_s": window_s, "due": due, "sent": sent,
            "skipped": babbler.skipped, "received": len(stamps),
            "sent_ratio_to_due": sent / due,
            "span_s": stamps[-1] - stamps[0] if len(stamps) > 1 else 0.0}


def bench_babbler(window_s: float = 1.0) -> list[dict]:
    """One row per rate of ``RATES_HZ``; prints them."""
    rows = [babbler_row(hz, window_s, f"bench-babble-{os.getpid()}-{i}")
            for i, hz in enumerate(RATES_HZ)]
    print(f"{'babbler Hz':>10} {'due':>6} {'sent':>6} {'skipped':>7} {'sent/due':>8} "
          f"{'span s':>7}")
    for r in rows:
        print(f"{r['rate_hz']:10.0f} {r['due']:6d} {r['sent']:6d} {r['skipped']:7d} "
              f"{r['sent_ratio_to_due']:8.3f} {r['span_s']:7.3f}")
    return rows
