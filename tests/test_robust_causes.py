"""A child's failure is reported by its first error line, not its last (issue 17, item 5):
a bad multicast group read ``UdpMulticastBus was not properly shut down`` (what python-can
prints as the process exits), the cause being one line above in the stderr file."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hil.errors import RunError
from hil.rundir.writer import READY_WAIT_S
from hil.runs.children import Child, first_error
from hil.runs.lineup import NODE_READY_S, ready_timeout_s

ROOT = Path(__file__).resolve().parents[1]


def test_the_first_error_line_not_what_follows_it():
    assert first_error(["warning: bus load 80 %",
                        "error: cannot open CAN bus udp_multicast:10.1.2.3: could not create",
                        "UdpMulticastBus was not properly shut down", ""]) == \
        "cannot open CAN bus udp_multicast:10.1.2.3: could not create"


def test_a_traceback_gives_its_exception_line():
    lines = ["Traceback (most recent call last):", '  File "x.py", line 1, in <module>',
             "    f()", "KeyError: '0x6076 was not found'", "",
             "During handling of the above exception, another exception occurred:",
             "Traceback (most recent call last):", '  File "y.py", line 2', "OSError: late",
             "VirtualBus was not properly shut down"]
    assert first_error(lines) == "KeyError: '0x6076 was not found'"


def test_without_error_or_traceback_the_first_line_that_is_no_warning():
    assert first_error(["warning: slow", "Segmentation fault", "more"]) == "Segmentation fault"
    assert first_error(["warning: only this"]) == "warning: only this"
    assert first_error([]) == "no message"


@pytest.mark.skipif(os.geteuid() != 0, reason="a private network namespace needs root")
def test_a_bad_multicast_group_is_reported_by_its_cause(tmp_path):
    bus = tmp_path / "bus.yaml"
    bus.write_text("interface: udp_multicast\nchannel: 10.1.2.3\nport: 43113\n"
                   "private_netns: true\n")
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run",
                           str(ROOT / "configs" / "paper_fig3.yaml"), "--bus", str(bus),
                           "--mode", "lockstep", "--no-recording", "--out",
                           str(tmp_path / "out")], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 1
    last = proc.stderr.strip().splitlines()[-1]
    # the exit code may not be reaped yet when its stdout ends (it reads 1 or None)
    assert last.startswith("error: the logger process did not report 'ready' (exit code "), last
    assert last.endswith("): cannot open CAN bus udp_multicast:10.1.2.3: could not create or "
                         "configure socket"), last
    assert "not properly shut down" not in last


def test_a_node_still_starting_is_told_apart_from_one_that_ended(tmp_path):
    """A process that says nothing: "in N s (still running)"; one whose output ends: its exit
    code, reaped (it read "exit code None" when the code was not reaped yet)."""
    quiet = Child("drive", [sys.executable, "-c", "import time; time.sleep(30)"], tmp_path)
    with pytest.raises(RunError, match=r"did not report 'ready' in 0.3 s \(still running\)"):
        quiet.wait_for("ready", 0.3)
    quiet.stop()
    ended = Child("logger", [sys.executable, "-c", "import sys; sys.exit(3)"], tmp_path)
    with pytest.raises(RunError, match=r"did not report 'ready' \(exit code 3\)"):
        ended.wait_for("ready", 30.0)


def test_a_lockstep_node_is_given_its_writers_wait_on_top_of_its_start():
    """In lockstep a node waits up to READY_WAIT_S for its table writer before it says
    "ready": the orchestrator waits that much longer (an emulated guest beside a CPU hog took
    more than the 60 s left over, and four lockstep runs failed to start)."""
    assert ready_timeout_s("realtime") == NODE_READY_S
    assert ready_timeout_s("lockstep") == NODE_READY_S + READY_WAIT_S
