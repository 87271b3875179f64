"""Causes as they happened (issue 17, items 2 and 5, the master's side), against the scripted
plant (``scripted_plant``) on a fake bus and clock:

- a drive stopped or reset by a foreign NMT command says so in its heartbeat or boot-up, and
  the outcome's reason says that and when (it read ``node_lost: no TPDO from the plant for
  1.0 s`` while the controller had logged ``drive reports STOPPED``);
- a drive in OPERATION ENABLED that no longer applies the commanded force (a foreign SDO
  write of 0x6060 := 0 mid-run) is a fault: the run does not end ``completed`` (it did, exit
  0, after 3,802 cycles without force); a healthy drive at saturation and through sign
  changes raises no such fault.
"""

import struct

import can
import pytest

from hil.control.applied import ForceWatch
from test_control_node import bench, column  # noqa: F401 (the fixture)

AT = 20  # the law step after which the foreign tool acts


def _foreign(node, plant, cob_id, data):
    """A frame from a tool on the bus that is not the master: the plant answers it, and
    the answer comes on the bus as any frame would."""
    node.bus.put(plant.answer(can.Message(arbitration_id=cob_id, data=data,
                                          is_extended_id=False)))


def _sdo_write(node, plant, index, value):
    _foreign(node, plant, 0x601, struct.pack("<BHBi", 0x23, index, 0, value))


@pytest.mark.parametrize("command, said", [(0x02, "left OPERATIONAL, reports STOPPED since t = 0.0"),
                                            (0x81, "was reset (NMT boot-up at t = 0.0")])
def test_a_foreign_nmt_command_is_the_reason_of_the_lost_drive(bench, command, said):
    plants = []

    def on_step(node, n):
        if n == AT:
            _foreign(node, plants[0], 0x000, bytes((command, 1)))

    node, rep, plant, bus, rows = bench(script=plants.append, on_step=on_step,
                                        duration_s=0.1)
    assert rep.outcome == "node_lost"
    assert rep.reason.startswith("drive " + said), rep.reason
    assert ": it sends no PDO; no TPDO from the plant for 1.0 s" in rep.reason
    assert [e[3] for e in rep.events if e[2] == "nmt"][-1].startswith("drive reports")


def test_a_plant_silent_in_operational_keeps_the_silence_as_its_reason(bench):
    def script(plant):
        plant.dropped.update({(n, "drive") for n in range(8, 10_000)})
        plant.dropped.update({(n, "encoder") for n in range(8, 10_000)})

    node, rep, *_ = bench(script=script, duration_s=0.1)
    assert rep.outcome == "node_lost" and rep.reason.startswith("no TPDO from the plant")


def test_a_foreign_write_of_mode_0_mid_run_is_a_drive_fault(bench):
    plants = []

    def on_step(node, n):
        if n == AT:
            _sdo_write(node, plants[0], 0x6060, 0)

    node, rep, plant, bus, rows = bench(script=plants.append, on_step=on_step,
                                        duration_s=0.2)
    assert rep.outcome == "drive_fault", (rep.outcome, rep.reason)
    assert "applies no force while OPERATION_ENABLED" in rep.reason
    assert [e[2] for e in rep.events].count("drive_fault") == 1
    # found within the tolerance: delay + watchdog cycles after the write took effect
    assert rep.cycles <= AT + 1 + node.supervisor.force.cycles + 1


def test_a_foreign_write_of_mode_0_under_recover_is_not_a_clean_run(bench):
    plants = []

    def on_step(node, n):
        if n == AT:
            node.supervisor.on_fault = "recover"
            _sdo_write(node, plants[0], 0x6060, 0)

    node, rep, plant, bus, rows = bench(script=plants.append, on_step=on_step,
                                        duration_s=0.2)
    assert rep.outcome == "drive_fault" and "0 recovered" in rep.reason, rep.reason
    assert rep.cycles == 200 and rep.downtime_cycles > 100


def test_the_healthy_scripted_drive_raises_no_force_fault(bench):
    node, rep, plant, bus, rows = bench(duration_s=0.2)
    u = column(node, rows, "force_cmd")
    assert max(abs(v) for v in u) >= node.supervisor.force.far_n  # there was force to judge
    assert rep.outcome == "completed" and not node.supervisor.force.failing


def _watch(delay=1):
    return ForceWatch(limit_n=200.0, resolution_n=0.1, delay_cycles=delay, watchdog_cycles=10)


def _drive(commands, delay, limit_n=200.0, res_n=0.1, broken_from=None):
    """What a drive reports at each cycle: the command ``delay`` cycles ago, clipped and
    quantised; 0 from ``broken_from`` on."""
    out = []
    for k in range(len(commands)):
        u = commands[k - delay] if k >= delay else 0.0
        applied = max(-limit_n, min(limit_n, round(u / res_n) * res_n))
        out.append(0.0 if broken_from is not None and k >= broken_from else applied)
    return out


@pytest.mark.parametrize("delay", [1, 3])
def test_saturation_and_sign_changes_are_no_force_fault(delay):
    w = _watch(delay)
    commands = [(-1) ** (k // 7) * (500.0 if k % 3 else 12.0) for k in range(2000)]
    commands += [0.0] * 30 + [250.0] * 50 + [-250.0] * 50 + [0.05] * 40
    applied = _drive(commands, delay)
    assert not any(w.cycle(a, u) for a, u in zip(applied, commands)) and not w.failing


@pytest.mark.parametrize("delay", [1, 3])
def test_a_drive_reporting_0_n_for_n_cycles_of_far_commands_trips_once(delay):
    w = _watch(delay)
    commands = [150.0] * 100
    applied = _drive(commands, delay, broken_from=40)
    trips = [k for k, (a, u) in enumerate(zip(applied, commands)) if w.cycle(a, u)]
    assert trips == [40 + w.cycles - 1] and w.cycles == delay + 10 and w.failing
    assert w.far_n == 10.0 and w.zero_n == pytest.approx(0.2)


def test_a_command_near_0_is_never_judged_and_a_missing_report_changes_nothing():
    w = _watch()
    assert not any(w.cycle(0.0, 9.9) for _ in range(100))  # below far: 0 N may be right
    for _ in range(5):
        w.cycle(150.0, 150.0)
    for _ in range(50):
        assert not w.cycle(float("nan"), 150.0)
    assert w.not_applying == 0
