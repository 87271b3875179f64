"""Long recorded runs in bounded resources: the nodes' recording files opened together (no
merge, which held the whole recording in memory at the end of the run), the end of a run
reading only what its summary needs, and no lockstep reference a long run could not hold."""

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hil.config.scenario import load_scenario
from hil.errors import RecordingError
from hil.recording import viewer
from hil.rundir.files import read_node
from hil.rundir.schema import CONTROLLER, RunDir
from hil.rundir.stream import StreamFile, read_stream
from hil.runs.orchestrator import REFERENCE_LIMIT_BYTES, lockstep_reference

ROOT = Path(__file__).resolve().parents[1]


def test_recordings_are_the_merged_file_else_the_nodes_files_with_data(tmp_path):
    rd = RunDir(tmp_path)
    assert rd.recordings() == []
    rd.node_recording("controller").write_bytes(b"")  # a recorder that wrote nothing
    assert rd.recordings() == []
    rd.node_recording("controller").write_bytes(b"x")
    rd.node_recording("drive").write_bytes(b"x")
    assert rd.recordings() == [rd.node_recording("drive"), rd.node_recording("controller")]
    rd.recording.write_bytes(b"x")  # a MIL run, or a HIL run merged before
    assert rd.recordings() == [rd.recording]


def test_view_gives_rerun_every_file_of_the_run(tmp_path, monkeypatch):
    rd = RunDir(tmp_path)
    for node in ("drive", "controller"):
        rd.node_recording(node).write_bytes(b"x")
    started = []

    class Rerun:
        def __init__(self, argv, env, **popen_kwargs):
            started.append(argv)
            self.returncode = 0

        def wait(self, timeout=None):
            return 0

        def poll(self):
            return 0

    monkeypatch.setenv("DISPLAY", ":0")  # the native viewer: one Popen, the files given
    monkeypatch.setattr(viewer.subprocess, "Popen", Rerun)
    monkeypatch.setattr(viewer, "rerun_env", dict)
    assert viewer.view(tmp_path, web=False) == 0
    (argv,) = started
    assert argv[1:] == [str(rd.node_recording("drive")), str(rd.node_recording("controller"))]


def test_view_of_a_directory_without_recording_says_so_in_one_line(tmp_path):
    with pytest.raises(RecordingError) as err:
        viewer.view(tmp_path, web=False)
    assert "holds no recording (none of recording.rrd, drive.rrd, controller.rrd)" in str(
        err.value) and "\n" not in str(err.value)


def test_a_table_read_for_some_columns_equals_those_of_the_whole(tmp_path):
    n = 2500
    rng = np.random.default_rng(7)
    table = CONTROLLER.from_columns({c: rng.normal(size=n) for c in CONTROLLER.columns}, n)
    path = RunDir(tmp_path).node_table("controller")
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    f = StreamFile(fd, "controller", CONTROLLER.columns)
    for k in range(0, n, 500):  # five blocks, as a node's writer makes them
        f.write(table.array[k:k + 500])
    os.ftruncate(fd, f.close())
    os.close(fd)
    wanted = ("seq", "force_cmd", "not_a_column", "sigma")
    part = read_node(tmp_path, "controller", wanted)
    assert part.complete and part.table.columns == ("seq", "force_cmd", "sigma")
    for c in part.table.columns:
        assert np.array_equal(part.table[c], table[c]), c
    whole = read_stream(path)
    assert whole.table.columns == CONTROLLER.columns and np.array_equal(whole.table.array,
                                                                        table.array)
    size = path.stat().st_size  # cut short: the columns of the whole blocks before the cut
    with open(path, "r+b") as f:
        f.truncate(size - 100)
    cut = read_stream(path, ("sigma",))
    assert not cut.complete and len(cut.table) == 2000
    assert np.array_equal(cut.table["sigma"], table["sigma"][:len(cut.table)])


def test_a_long_run_has_no_lockstep_reference_it_could_not_hold():
    base = load_scenario(ROOT / "configs" / "paper_fig4.yaml")
    long = replace(base, run=replace(base.run, duration_s=600.0))
    ref = lockstep_reference(long, {})["lockstep_reference"]
    assert ref["source"] == "none"
    assert ref["reason"].startswith("a MIL run of 600000 cycles would take 1843 MB in the "
                                    f"orchestrator, over the {REFERENCE_LIMIT_BYTES / 1e6:.0f}")
    short = replace(base, run=replace(base.run, duration_s=0.5, settle_time_s=0.2))
    assert lockstep_reference(short, {})["lockstep_reference"]["source"].startswith("MIL")
