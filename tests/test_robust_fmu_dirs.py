"""Extracted FMU directories are removed on every exit path (issue 17, item 6): a process that
exits without closing its plant, and one killed by SIGKILL (removed by the next plant opened).
Before, each bad-EDS run and each killed drive left one in the temporary directory."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from hil.config.scenario import Scenario
from hil.plant.fmu import EXTRACT_PREFIX, CranePlant

ROOT = Path(__file__).resolve().parents[1]
OPEN = """
import sys, time
from hil.config.scenario import Scenario
from hil.plant.fmu import CranePlant
plant = CranePlant(sys.argv[1], Scenario().plant.fmu_start_values(), 2.24)
print(plant._unzipdir, flush=True)
sys.stdin.readline()  # (the parent has seen the directory: exit now, or wait to be killed)
if sys.argv[2] == "wait":
    time.sleep(60)
"""


def _open_in_a_child(crane_fmu: Path, how: str) -> tuple[subprocess.Popen, Path]:
    """A child that opens a plant, says its directory and, once this process has seen it
    there (before, an exiting child could remove it first), exits or waits (``how``)."""
    proc = subprocess.Popen([sys.executable, "-c", OPEN, str(crane_fmu), how], cwd=ROOT,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    unzip_dir = Path(proc.stdout.readline().strip())
    assert unzip_dir.name.startswith(f"{EXTRACT_PREFIX}{proc.pid}-") and unzip_dir.is_dir()
    proc.stdin.write("\n")
    proc.stdin.flush()
    return proc, unzip_dir


def test_a_plant_not_closed_is_removed_at_the_process_exit(crane_fmu):
    proc, unzip_dir = _open_in_a_child(crane_fmu, "exit")
    assert proc.wait(60) == 0
    assert not unzip_dir.exists()


def test_a_killed_process_leaves_its_fmu_to_the_next_plant_opened(crane_fmu):
    proc, unzip_dir = _open_in_a_child(crane_fmu, "wait")
    proc.send_signal(signal.SIGKILL)
    proc.wait(60)
    assert unzip_dir.is_dir()  # SIGKILL runs no exit handler
    with CranePlant(crane_fmu, Scenario().plant.fmu_start_values(), 2.24) as plant:
        assert not unzip_dir.exists()
        mine = Path(plant._unzipdir)
        assert mine.parent == Path(tempfile.gettempdir()) and mine.is_dir()
    assert not mine.exists()
