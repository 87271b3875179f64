"""The force path from the law to the FMU's input, as docs/design.md lists it, is the one a
traced lockstep run over the UDP bus takes (``force_path.py`` says how the command is
traced), and it passes through at most ``MAX_FILES`` files of the repository."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_FILES = 9  # issue 15: the force path on the UDP hot path


def _documented() -> dict[str, set[str]]:
    text = (ROOT / "docs" / "design.md").read_text()
    block = text.split("<!-- force path:")[1].split("<!-- end of the force path -->")[0]
    path = {}
    for row in re.findall(r"^\| `([^`]+)` \| (.+) \|$", block, re.M):
        path[row[0]] = set(re.findall(r"`([^`]+)`", row[1]))
    return path


def _traced(hits: list[list[str]]) -> dict[str, set[str]]:
    path: dict[str, set[str]] = {}
    for file, function, caller_file, caller in hits:
        for f, fn in ((file, function), (caller_file, caller)):
            if f and not f.startswith(("tests/", "external:")):
                path.setdefault(f, set()).add(fn)
    return path


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("ip") is None,
                    reason="needs root and iproute2 for a private namespace")
def test_the_traced_force_path_is_the_documented_one_within_nine_files(crane_fmu):
    from hil.bus.netns import PrivateNetns

    with PrivateNetns() as ns:
        out = subprocess.run(ns.prefix + [sys.executable, str(ROOT / "tests" / "force_path.py"),
                                          "239.74.163.23", "43143"],
                             cwd=ROOT, capture_output=True, text=True, timeout=300,
                             env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout.splitlines()[-1])
    assert result["outcome"] == "completed" and result["reached_fmu"]
    traced = _traced(result["hits"])
    assert traced == _documented()
    assert len(traced) <= MAX_FILES
    assert "hil/control/cycles.py" in traced and "hil/plant/fmu.py" in traced


def test_the_documented_force_path_names_files_and_functions_that_exist():
    """Each function is defined in its file (the codec's generated ones by the name it
    compiles them under)."""
    for file, functions in _documented().items():
        source = (ROOT / file).read_text()
        for fn in functions:
            name = re.escape(fn.split(".")[-1])
            assert re.search(rf'def {name}\b|"{name}"', source), (file, fn)
