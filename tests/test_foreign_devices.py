"""The project's master against devices it never saw (issue 16, item 1 and 3): a standard CiA
402 CST drive and CiA 406 encoder on canopen's ``LocalNode`` (``tests/foreign_devices.py``),
their own EDS files (``tests/data/foreign_*.eds``), node ids 3 and 4, brought up from a bus
file in ros2_canopen's form (``tests/data/ros2_bus.yml``, loaded unmodified), in real time on
the UDP bus in a private namespace: bring-up in Lely's order, only the objects the devices
have written, the run to ``completed``. The tracking is compared with the MIL run of the same
scenario: the foreign drive integrates the wall time between SYNCs as a physical one does,
MIL's time is exact, so a real-time run tracks close to MIL, not bit for bit."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hil.bus.canlog import read_log
from hil.bus.transport import BusConfig
from hil.config.loader import dump_yaml
from hil.config.scenario import load_scenario
from hil.rundir.files import read_node
from hil.runs.mil import run_mil

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
BUS_FILE = DATA / "ros2_bus.yml"
needs_root = pytest.mark.skipif(os.geteuid() != 0 or shutil.which("ip") is None,
                                reason="needs root and iproute2 for a private namespace")


def _scenario(tmp_path: Path, duration_s: float):
    sc = load_scenario(ROOT / "configs" / "paper_fig3.yaml")
    # the master's watchdog at 100 cycles (default 10): the foreign drive is a Python thread
    # of canopen's LocalNode, and a stall of the host (0.56 % steal, 10-20 ms, in a CI run)
    # kept it from answering for 10 cycles; what the test asks is the bring-up and the run
    sc = replace(sc, run=replace(sc.run, duration_s=duration_s, settle_time_s=1.0),
                 network=str(BUS_FILE), master=replace(sc.master, watchdog_cycles=100))
    dump_yaml(sc, tmp_path / "scenario.yaml")
    return sc


def _run(tmp_path: Path, crane_fmu, mode: str, duration_s: float, port: int):
    """The foreign devices and ``crane-hil controller`` (and ``crane-hil log``) in one
    private namespace; (the controller's exit code, its stderr)."""
    from hil.bus.netns import PrivateNetns

    sc = _scenario(tmp_path, duration_s)
    bus = BusConfig(interface="udp_multicast", channel="239.74.163.16", port=port,
                    private_netns=True)
    dump_yaml(bus, tmp_path / "bus.yaml")
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{ROOT / 'tests'}"}
    cli = [sys.executable, "-m", "hil.cli"]
    with PrivateNetns() as ns:
        logger = subprocess.Popen(ns.prefix + cli + ["log", "--bus", str(tmp_path / "bus.yaml"),
                                                     "--out", str(tmp_path / "frames.blf")],
                                  cwd=ROOT, env=env)
        devices = subprocess.Popen(
            ns.prefix + [sys.executable, str(ROOT / "tests" / "foreign_devices.py"),
                         bus.channel, str(port), "3", "4", str(tmp_path / "scenario.yaml"),
                         str(crane_fmu), str(duration_s + 30)],
            cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
        try:
            assert "ready" in devices.stdout.readline()
            ctrl = subprocess.run(
                ns.prefix + cli + ["controller", str(tmp_path / "scenario.yaml"), "--bus",
                                   str(tmp_path / "bus.yaml"), "--mode", mode, "--out",
                                   str(tmp_path), "--no-recording"],
                cwd=ROOT, env=env, capture_output=True, text=True, timeout=120 + duration_s)
        finally:
            for p in (devices, logger):
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
    return sc, ctrl


def _sdo_sequence(blf: Path, node_id: int) -> list[tuple[str, int, int, int | None]]:
    """(r or w, index, sub, value) of the master's expedited SDO requests to a node."""
    out = []
    for f in read_log(blf):
        if f.arbitration_id != 0x600 + node_id:
            continue
        d, ccs = bytes(f.data), f.data[0] >> 5
        index, sub = int.from_bytes(d[1:3], "little"), d[3]
        if ccs == 1:
            out.append(("w", index, sub, int.from_bytes(d[4:8], "little")))
        elif ccs == 2:
            out.append(("r", index, sub, None))
    return out


@needs_root
def test_the_master_brings_up_and_runs_a_foreign_drive_and_encoder_in_real_time(crane_fmu, tmp_path):
    sc, ctrl = _run(tmp_path, crane_fmu, "realtime", 4.0, 43131)
    assert ctrl.returncode == 0, ctrl.stderr[-2000:]
    assert json.loads(ctrl.stdout.strip().splitlines()[-1])["outcome"] == "completed"
    table = read_node(tmp_path, "controller").table
    mil = run_mil(sc, crane_fmu)
    rms_hil = float(np.sqrt(np.mean((table["x_meas"] - table["x_ref"]) ** 2)))
    rms_mil = float(np.sqrt(np.mean((mil.signals["x"] - mil.signals["x_ref"]) ** 2)))
    print(f"tracking RMS {rms_hil * 1e3:.3f} mm, MIL {rms_mil * 1e3:.3f} mm: "
          f"{rms_hil / rms_mil:.3f} x MIL; missing TPDOs {int(np.sum(table['missing']))}")
    assert rms_hil / rms_mil < 1.5  # the same law on the same crane, wall time per SYNC
    drive, encoder = (_sdo_sequence(tmp_path / "frames.blf", n) for n in (3, 4))
    print("drive SDO:", [(rw, hex(i), s, v) for rw, i, s, v in drive])
    print("encoder SDO:", [(rw, hex(i), s, v) for rw, i, s, v in encoder])
    written = {(i, s) for rw, i, s, _ in drive + encoder if rw == "w"}
    assert not written & {(0x1006, 0), (0x1019, 0), (0x1016, 1), (0x6072, 0), (0x6007, 0)}
    # identity before configuration, configuration before start: Lely's order
    assert drive[0][:3] == ("r", 0x1000, 0) and drive[1][:3] == ("r", 0x1018, 1)
    assert ("w", 0x1400, 1, 0x80000203) in drive and ("w", 0x1800, 1, 0x183) in drive
    assert ("w", 0x1017, 0, 100) in drive and ("w", 0x6060, 0, 10) in drive
    assert ("w", 0x1800, 1, 0x184) in encoder


@needs_root
def test_lockstep_is_refused_against_a_drive_that_does_not_step_per_sync(crane_fmu, tmp_path):
    _, ctrl = _run(tmp_path, crane_fmu, "lockstep", 2.0, 43133)
    assert ctrl.returncode != 0
    error = [line for line in ctrl.stderr.splitlines() if line.startswith("error")]
    assert error == ["error: lockstep refused: trolley_drive (node 3) has no 0x2001 "
                     "(steps per SYNC = 1 in its EDS): it may not step once per SYNC; run it "
                     "in realtime"], ctrl.stderr[-2000:]
