"""The drive's state belongs to its master, end to end (issue 17, item 2): a lockstep run of
the paper's Fig. 4 scenario on the virtual bus (its three nodes are threads of this process),
and a foreign tool on the same bus, canopen's own ``SdoClient`` (a ``canopen.Network`` with a
``RemoteNode`` of the drive's EDS), that acts mid-run:

- it writes the mode of operation 0x6060 := 0, the max torque 0x6072 := 0 and the SYNC
  period 0x1006 := 0: each is refused with abort 0x08000022 (present device state), and the
  run is unaffected: ``completed``, equal to the MIL run bit for bit, the three refusals
  counted ``sdo_refused`` in the summary and reported in the drive's events (before, each
  was taken: 0x6060 := 0 made the drive apply 0 N for 3,802 cycles, the run ``completed``);
- it takes the path still open to it, Disable operation by SDO (0x6040 := 0x07, SWITCHED ON:
  the write is taken there), then 0x6072 := 0 or 0x6060 := 0, and the master's next RPDO
  enables the drive again: the drive applies no force in OPERATION ENABLED, which the
  master's supervisor sees (0x6077 against its commands): the run never ends ``completed``.
"""

from __future__ import annotations

import queue
import struct
import threading

import can
import canopen
import numpy as np
import pytest

from hil.bus.transport import BusConfig
from hil.canopen.cia301 import ABORT_DEVICE_STATE
from hil.rundir.files import read_node
from hil.rundir.schema import SIGNALS
from hil.runs.mil import run_mil
from hil.runs.lineup import ThreadLineup
from hil.runs.orchestrator import run_hil
from test_canopen import EDS
from test_hil import no_leaks, scenario  # noqa: F401 (autouse)

DRIVE_ID = 1
AT_SYNCS = 600  # the master's SYNCs before the tool acts (time zero comes after about 10)
GUARDED = ((0x6060, 0), (0x6072, 0), (0x1006, 0))


def _foreign_tool(channel: str, act, out: dict) -> threading.Thread:
    """canopen's SdoClient on the run's bus, acting (``act(node, out)``) once the master has
    sent ``AT_SYNCS`` SYNCs; started before the run, it ends with it."""
    bus = can.Bus(interface="virtual", channel=channel)
    net = canopen.Network(bus)
    net.connect()
    node = net.add_node(DRIVE_ID, str(EDS / "crane_drive.eds"))
    node.sdo.RESPONSE_TIMEOUT = 2.0  # a loaded machine: the drive thread shares the GIL
    reached, syncs = threading.Event(), [0]

    def on_sync(cob_id, data, timestamp):
        syncs[0] += 1
        if syncs[0] >= AT_SYNCS:
            reached.set()

    net.subscribe(0x080, on_sync)

    def main():
        try:
            if reached.wait(120):
                out["at_sync"] = syncs[0]
                act(node, out)
                out["until_sync"] = syncs[0]
        except Exception as exc:  # noqa: BLE001 - the test reads it
            out["error"] = repr(exc)
        finally:
            net.disconnect()

    thread = threading.Thread(target=main, daemon=True)
    thread.start()
    return thread


def _run(monkeypatch, tmp_path, act, name):
    """The run, with the tool on its bus: the lineup gives the run a channel of its own, and
    the tool joins it as soon as the lineup's buses are open (before any node starts)."""
    out: dict = {}
    tools = []
    enter = ThreadLineup.__enter__

    def entered(lineup):
        opened = enter(lineup)
        tools.append(_foreign_tool(lineup.bus.channel, act, out))
        return opened

    monkeypatch.setattr(ThreadLineup, "__enter__", entered)
    sc = scenario("paper_fig4", 2.0)
    try:
        run = run_hil(sc, BusConfig(interface="virtual", channel=f"sdo-guard-{name}"),
                      "lockstep", tmp_path / "run", record=False)
    finally:
        for tool in tools:
            tool.join(10)
    assert len(tools) == 1 and "error" not in out, out
    return sc, run, out


def _write_guarded(node, out):
    """Each guarded object := 0 by SDO, then read back."""
    for index, sub in GUARDED:
        try:
            node.sdo[index].raw = 0
            out[f"{index:#x}"] = "taken"
        except canopen.SdoAbortedError as exc:
            out[f"{index:#x}"] = exc.code
        out[f"{index:#x} after"] = node.sdo[index].raw


def test_a_foreign_sdo_client_cannot_change_the_mode_limit_or_period_mid_run(
        monkeypatch, tmp_path, crane_fmu):
    sc, run, out = _run(monkeypatch, tmp_path, _write_guarded, "refused")
    print(f"tool acted at SYNC {out.get('at_sync')}..{out.get('until_sync')}: {out}")
    assert AT_SYNCS <= out["at_sync"] and out["until_sync"] < sc.n_cycles  # mid-run
    assert [out[f"{i:#x}"] for i, _ in GUARDED] == [ABORT_DEVICE_STATE] * 3
    assert (out["0x6060 after"], out["0x6072 after"], out["0x1006 after"]) == (10, 2000, 1000)
    s = run.summary
    assert run.outcome == "completed", s["run"]
    assert s["faults"]["rejected_frames"]["drive"] == {"sdo_refused": 3}
    texts = [e["text"] for e in read_node(run.out, "drive").events
             if e["kind"] == "frame_rejected"]
    assert len(texts) == 3 and all("in OPERATION_ENABLED: refused, abort 0x08000022" in t
                                   for t in texts), texts
    mil = run_mil(sc, crane_fmu)  # the run unaffected: lockstep equals MIL bit for bit
    for column in SIGNALS.columns:
        assert np.array_equal(run.signals[column], mil.signals[column]), column


def _disable_then(index: int, size: int):
    def act(node, out):
        """Disable operation and the write, sent back to back on the tool's network (each
        SDO answer awaited, the master's next RPDO enabled the drive again before the write
        every time: refused), then the master's RPDO enables the drive again; a SYNC between
        the two may still come first (the write is refused): tried again."""
        replies: queue.Queue = queue.Queue()
        node.network.subscribe(0x580 + DRIVE_ID, lambda cob_id, data, t: replies.put(data))
        for attempt in range(1, 21):
            for obj, value, n in ((0x6040, 0x07, 2), (index, 0, size)):
                node.network.send_message(0x600 + DRIVE_ID, struct.pack(
                    "<BHBI", 0x23 | (4 - n) << 2, obj, 0, value))
            answers = [bytes(replies.get(timeout=5)) for _ in range(2)]
            assert answers[0][0] == 0x60, answers  # Disable operation: taken
            if answers[1][0] == 0x60:
                out["attempts"] = attempt
                return
            assert struct.unpack_from("<I", answers[1], 4)[0] == ABORT_DEVICE_STATE, answers
    return act


@pytest.mark.parametrize("index, size", [(0x6072, 2), (0x6060, 1)])
def test_a_drive_enabled_again_after_a_foreign_write_never_ends_the_run_completed(
        monkeypatch, tmp_path, index, size):
    sc, run, out = _run(monkeypatch, tmp_path, _disable_then(index, size), f"{index:x}")
    s = run.summary["run"]
    print(f"0x{index:04X} := 0 taken after {out.get('attempts')} attempt(s) at SYNC "
          f"{out.get('at_sync')}: {s['outcome']}: {s['reason']}")
    assert out.get("attempts"), out
    assert run.outcome == "drive_fault", s
    # what the supervisor saw: the drive enabled again applying no force, or the moment it
    # was not enabled (SWITCHED ON) if a TPDO showed it
    assert ("applies no force while OPERATION_ENABLED" in s["reason"]
            or "left OPERATION_ENABLED" in s["reason"]), s["reason"]
    assert s["cycles"] < sc.n_cycles
