"""A bad-EDS run leaves no extracted FMU behind (issue 17, "Undetected": each bad-EDS run
leaked one fmpy directory in the temporary directory, since its drive opened the FMU before
the EDS problem ended it). ``tests/test_robust_fmu_dirs.py`` tests the plant's own removal at
the process's exit and after a SIGKILL; this runs ``crane-hil run`` end to end in a process
of its own whose temporary directory is the test's, with a truncated drive EDS."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CANOPEN = ROOT / "configs" / "canopen"


def test_a_run_with_a_truncated_eds_ends_at_once_and_leaves_no_fmu_extracted(tmp_path):
    net = tmp_path / "net"
    shutil.copytree(CANOPEN, net)
    eds = net / "crane_drive.eds"
    text = eds.read_text()
    eds.write_text(text[:text.index("\n[6")])  # every CiA 402 object gone
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run",
                           str(ROOT / "configs" / "paper_fig3.yaml"), "--bus", "virtual",
                           "--mode", "lockstep", "--network", str(net / "crane.yaml"),
                           "--out", str(tmp_path / "out")],
                          cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, PYTHONPATH=str(ROOT), TMPDIR=str(tmp)))
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert f"{eds}: nodes.drive: " in proc.stderr
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp.iterdir()) == []  # no crane-hil-fmu-*, no fmpy dir
