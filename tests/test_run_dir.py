"""The run directory is checked, locked and cleared before anything runs: a bad --out is one
error line at once, two runs never write one directory, a new run leaves nothing of the old."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil.bus.netns import list_namespaces
from hil.errors import RunDirError
from hil.rundir.prepare import MIN_FREE_MIB, prepare_run_dir, release_run_dir
from hil.rundir.schema import NODES, RunDir

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "paper_fig3.yaml"
ROOT_AND_UNSHARE = pytest.mark.skipif(
    os.geteuid() != 0 or not shutil.which("unshare"),
    reason="needs root and unshare: the test mounts a tmpfs in a mount namespace of its own")
COMMANDS = {
    "mil": ["mil", str(CONFIG)],
    "run": ["run", str(CONFIG), "--bus", "virtual", "--mode", "lockstep"],
    "drive": ["drive", str(CONFIG), "--bus", "virtual", "--mode", "lockstep"],
    "controller": ["controller", str(CONFIG), "--bus", "virtual", "--mode", "lockstep"],
}


@pytest.fixture
def released():
    """Directories this test locks in-process, released at the end."""
    paths: list[Path] = []
    yield paths
    for path in paths:
        release_run_dir(path)


def _cli(*argv: str, timeout: float = 60, prefix: tuple[str, ...] = ()
         ) -> subprocess.CompletedProcess:
    return subprocess.run([*prefix, sys.executable, "-m", "hil.cli", *argv], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})


def _one_error_line(proc: subprocess.CompletedProcess, text: str) -> None:
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("error: run directory ")
    assert text in proc.stderr, proc.stderr


@pytest.mark.parametrize("command", COMMANDS)
def test_an_out_that_is_a_file_fails_at_once_for_every_command(command, tmp_path):
    out = tmp_path / "a_file"
    out.write_text("not a directory\n")
    t0 = time.monotonic()
    proc = _cli(*COMMANDS[command], "--out", str(out))
    _one_error_line(proc, f"run directory {out}: exists and is not a directory")
    assert time.monotonic() - t0 < 30  # nothing ran (a drive alone would wait for a master)
    assert out.read_text() == "not a directory\n"


def test_missing_parents_are_created_like_mkdir_p(tmp_path, released):
    out = tmp_path / "a" / "b" / "run"
    released.append(out)
    assert prepare_run_dir(out).path == out and out.is_dir()


def test_a_file_on_the_way_is_one_line(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(RunDirError, match=r"file/run: cannot create it: Not a directory$"):
        prepare_run_dir(tmp_path / "file" / "run")


def _mounted(setup: str) -> tuple[str, ...]:
    """A command prefix that runs the command in a mount namespace of its own after ``setup``
    (a shell command): the tmpfs it mounts disappears with the process."""
    return ("unshare", "--mount", "--propagation", "private", "sh", "-c",
            f'{setup} && exec "$@"', "sh")


@ROOT_AND_UNSHARE
@pytest.mark.parametrize("command", ["mil", "drive"])
def test_a_read_only_directory_fails_at_once(command, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    proc = _cli(*COMMANDS[command], "--out", str(ro),
                prefix=_mounted(f"mount -t tmpfs -o ro,size=256m crane-hil-ro {ro}"))
    _one_error_line(proc, f"run directory {ro}: cannot write in it: Read-only file system")


@ROOT_AND_UNSHARE
def test_a_small_disk_fails_at_once(tmp_path):
    small = tmp_path / "small"
    small.mkdir()
    proc = _cli(*COMMANDS["controller"], "--out", str(small / "run"),
                prefix=_mounted(f"mount -t tmpfs -o size=64k crane-hil-small {small}"))
    _one_error_line(proc, f"run directory {small / 'run'}: 0.1 MiB free, a run needs at least "
                          f"{MIN_FREE_MIB} MiB")


@ROOT_AND_UNSHARE
def test_a_full_disk_fails_the_write_probe(tmp_path):
    full = tmp_path / "full"
    full.mkdir()
    code = ("from hil.errors import RunDirError\n"
            "from hil.rundir.prepare import prepare_run_dir\n"
            "try:\n"
            f"    prepare_run_dir({str(full)!r}, min_free_mib=0)\n"
            "except RunDirError as exc:\n"
            "    print(exc)\n")
    fill = f"dd if=/dev/zero of={full}/fill bs=4096 2>/dev/null; true"
    proc = subprocess.run([*_mounted(f"mount -t tmpfs -o size=64k crane-hil-full {full} && "
                                     f"{fill}"), sys.executable, "-c", code],
                          cwd=ROOT, capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.stdout == f"run directory {full}: cannot write in it: No space left on device\n"


def _result_files(rd: RunDir) -> list[Path]:
    for path in rd.results():
        path.write_text("old\n")
    return rd.results()


def test_a_new_run_removes_every_result_of_the_previous_one_and_nothing_else(tmp_path, released):
    rd = RunDir(tmp_path)
    old = _result_files(rd)
    assert {p.name for p in old} >= {"signals.csv", "summary.json", "recording.rrd",
                                     "frames.blf", "scenario.yaml", "bus.yaml",
                                     rd.node_table("drive").name, "controller_events.jsonl",
                                     "drive.json", "controller.rrd", "logger.stderr",
                                     "drive.stderr"}
    (tmp_path / "notes.txt").write_text("mine\n")
    (tmp_path / "report").mkdir()
    (tmp_path / "report" / "fig.png").write_text("")
    released.append(tmp_path)
    prepare_run_dir(tmp_path)
    assert not any(p.exists() for p in old)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".lock", "notes.txt", "report"]
    assert (tmp_path / "report" / "fig.png").exists()


def test_a_node_alone_replaces_only_its_own_files(tmp_path, released):
    rd = RunDir(tmp_path)
    _result_files(rd)
    released.append(tmp_path)
    prepare_run_dir(tmp_path, node="controller")
    left = {p for p in rd.results() if p.exists()}
    assert left == set(rd.results()) - set(rd.node_results("controller"))
    assert {p.name for p in rd.node_results("controller")} >= {
        rd.node_table("controller").name, "controller_events.jsonl", "controller.json",
        "controller.rrd"}


def _prepare_in_child(out: Path, node: str | None = None, via_shell: bool = False
                      ) -> subprocess.CompletedProcess:
    code = ("import sys\nfrom hil.errors import RunDirError\n"
            "from hil.rundir.prepare import prepare_run_dir\n"
            "try:\n"
            f"    prepare_run_dir({str(out)!r}, node={node!r})\n"
            "except RunDirError as exc:\n"
            "    sys.exit(f'error: {exc}')\n")
    argv = [sys.executable, "-c", code]
    if via_shell:  # a grandchild: its parent is the shell, not this process
        argv = ["sh", "-c", '"$@"; exit $?', "sh", *argv]
    return subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})


def test_a_second_run_into_a_locked_directory_fails_at_once(tmp_path, released):
    released.append(tmp_path)
    prepare_run_dir(tmp_path)
    assert (tmp_path / ".lock").read_text() == f"{os.getpid()}\n"
    for node in (None, *NODES):
        proc = _prepare_in_child(tmp_path, node, via_shell=True)
        assert proc.returncode == 1
        assert proc.stderr == (f"error: run directory {tmp_path}: in use by another run (it "
                               f"holds {tmp_path / '.lock'}); wait for it to end or choose "
                               "another directory\n")
    proc = _cli(*COMMANDS["mil"], "--out", str(tmp_path))
    _one_error_line(proc, "in use by another run")
    release_run_dir(tmp_path)
    assert _prepare_in_child(tmp_path).returncode == 0


def test_the_nodes_of_the_run_that_holds_the_lock_write_under_it(tmp_path, released):
    released.append(tmp_path)
    prepare_run_dir(tmp_path)
    (tmp_path / "scenario.yaml").write_text("the run's\n")
    for node in NODES:  # this process's children: `crane-hil run` starts its nodes so
        assert _prepare_in_child(tmp_path, node).returncode == 0
    assert (tmp_path / "scenario.yaml").exists()
    assert not (tmp_path / ".drive.lock").exists()


def test_a_drive_and_a_controller_alone_may_share_a_directory_two_drives_not(tmp_path,
                                                                               released):
    released.append(tmp_path)
    prepare_run_dir(tmp_path, node="drive")
    assert _prepare_in_child(tmp_path, "controller", via_shell=True).returncode == 0
    proc = _prepare_in_child(tmp_path, "drive", via_shell=True)
    assert proc.returncode == 1 and "another drive writes its files here" in proc.stderr
    proc = _prepare_in_child(tmp_path, None, via_shell=True)
    assert proc.returncode == 1 and "in use by another run" in proc.stderr


def test_the_lock_of_a_dead_process_is_taken_over(tmp_path, released):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom hil.rundir.prepare import "
         f"prepare_run_dir\nprepare_run_dir({str(tmp_path)!r})\nprint('locked', flush=True)\n"
         "time.sleep(600)\n"], cwd=ROOT, stdout=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        assert holder.stdout.readline() == "locked\n"
        with pytest.raises(RunDirError, match="in use by another run"):
            prepare_run_dir(tmp_path)
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert (tmp_path / ".lock").read_text() == f"{holder.pid}\n"  # stale: a dead pid
    released.append(tmp_path)
    prepare_run_dir(tmp_path)
    assert (tmp_path / ".lock").read_text() == f"{os.getpid()}\n"


def _udp_usable() -> bool:
    return os.geteuid() == 0 and shutil.which("ip") is not None


def test_two_concurrent_runs_the_second_fails_the_first_completes(tmp_path):
    """Over the private-namespace UDP bus where possible: the first run's drive and
    controller are processes writing under its lock."""
    cfg = tmp_path / "sc.yaml"
    # the drive's watchdog at 50 cycles (default 3): what the test asks is the lock, and a
    # stall of the host (a 3.6 ms gap in the SYNCs, with 0.56 % steal, in a CI run) tripped it
    cfg.write_text("name: twice\nrun: {duration_s: 3.0, settle_time_s: 1.0}\n"
                   "drive: {watchdog_cycles: 50}\n")
    out = tmp_path / "run"
    bus = "udp_multicast" if _udp_usable() else "virtual"
    argv = [sys.executable, "-m", "hil.cli", "run", str(cfg), "--out", str(out), "--bus", bus,
            "--mode", "realtime", "--no-recording"]
    first = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    try:
        deadline = time.monotonic() + 60
        while not (out / ".lock").exists() or (out / ".lock").read_text() != f"{first.pid}\n":
            assert time.monotonic() < deadline and first.poll() is None, "no lock taken"
            time.sleep(0.05)
        second = _cli("run", str(cfg), "--out", str(out), "--bus", "virtual", "--mode",
                      "lockstep")
        _one_error_line(second, "in use by another run")
        stdout, stderr = first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert first.returncode == 0, stderr
    assert (out / "summary.json").exists() and (out / "drive.json").exists()
    assert not [ns for ns in list_namespaces() if str(first.pid) in ns]


def test_this_process_may_prepare_its_directory_again(tmp_path, released):
    """In one process (the virtual bus runs the nodes as threads): a node writes under the
    process's own run, and a sequential second run clears the first's results."""
    released.append(tmp_path)
    prepare_run_dir(tmp_path)
    (tmp_path / "summary.json").write_text("{}\n")
    prepare_run_dir(tmp_path, node="drive")
    assert (tmp_path / "summary.json").exists()
    prepare_run_dir(tmp_path)
    assert not (tmp_path / "summary.json").exists()
