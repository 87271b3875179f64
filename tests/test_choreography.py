"""The one choreography of a HIL run (``hil.runs.orchestrator._choreograph``) on a lineup
that records what it is asked: the order of the steps, the same for processes and threads,
and that whatever started is stopped however the start ends."""

from dataclasses import replace
from pathlib import Path

import pytest

from hil.config.faults import parse_fault
from hil.config.scenario import load_scenario
from hil.errors import RunError, StartInterrupted
from hil.runs.children import Interrupts
from hil.runs.orchestrator import _choreograph

ROOT = Path(__file__).resolve().parents[1]


class Recorded:
    """A lineup that records each call; ``fail``: (step, exception) raised at that step."""

    def __init__(self, fail: tuple[str, Exception] | None = None):
        self.calls: list[str] = []
        self.failures = ["a failure the lineup found"]
        self.fail = fail

    def _do(self, step: str) -> None:
        self.calls.append(step)
        if self.fail and self.fail[0] == step:
            raise self.fail[1]

    def start_logger(self, stopped):
        self._do("start logger")

    def start_drive(self, stopped):
        self._do("start drive")

    def start_babbler(self, spec, stopped):
        self._do(f"start babbler {spec.id:#x}")

    def start_controller(self, stopped):
        self._do("start controller")

    def stop_controller(self):
        self._do("stop controller")

    def follow_controller(self):
        self._do("follow controller")

    def stop_babblers(self):
        self._do("stop babblers")

    def wait_drive(self, timeout_s):
        self._do(f"wait drive {timeout_s:g}")

    def stop(self):
        self._do("stop")

    def hold(self):  # the results' room (hil.rundir.space.Reservation), held in the run
        self._do("hold results' room")


@pytest.fixture
def scenario():
    s = load_scenario(ROOT / "configs" / "paper_fig4.yaml")
    babbles = tuple(parse_fault(f"babble:id={i},rate_hz=10,end_s=1") for i in ("0x123", "0x124"))
    return replace(s, run=replace(s.run, duration_s=3.0), faults=babbles)


def test_every_step_in_order(scenario):
    lineup = Recorded()
    failures = _choreograph(lineup, scenario, Interrupts(), lineup)
    assert lineup.calls == ["start logger", "start drive", "hold results' room",
                            "start babbler 0x123",
                            "start babbler 0x124", "start controller", "follow controller",
                            "stop babblers", "wait drive 13", "stop"]
    assert failures == ["a failure the lineup found"]


def test_a_stop_during_the_start_up_starts_nothing_more(scenario):
    lineup = Recorded(fail=("start drive", StartInterrupted("interrupted")))
    _choreograph(lineup, scenario, Interrupts(), lineup)
    assert lineup.calls == ["start logger", "start drive", "stop"]


def test_a_failed_start_stops_what_started_and_is_raised(scenario):
    lineup = Recorded(fail=("start controller", RunError("the controller did not start")))
    with pytest.raises(RunError, match="did not start"):
        _choreograph(lineup, scenario, Interrupts(), lineup)
    assert lineup.calls[-2:] == ["start controller", "stop"]


def test_a_stop_asked_before_the_controller_was_up_reaches_it_once_it_is(scenario):
    interrupts = Interrupts()
    interrupts.requested.set()  # as the signal handler does; no stop asked of the nodes yet
    lineup = Recorded()
    _choreograph(lineup, scenario, interrupts, lineup)
    assert lineup.calls.index("stop controller") == lineup.calls.index("start controller") + 1
