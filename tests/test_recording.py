"""Rerun recordings: every entity with one sample per cycle, figures equal to the summary."""

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hil.runs.mil import run_mil, write_mil
from hil.runs.orchestrator import run_hil
from hil.recording.layout import CONTROLLER_LAYOUT, DRIVE_LAYOUT
from hil.recording.rrd import read_recording, rerun_env
from hil.config.scenario import load_scenario
from hil.bus.transport import resolve_bus
from hil.rundir.schema import RunDir

ROOT = Path(__file__).resolve().parents[1]
DRIVE_ENTITIES = {"/" + e for e, _ in DRIVE_LAYOUT}
MASTER_ENTITIES = {"/" + e for e, _ in CONTROLLER_LAYOUT}


def short(name, seconds):
    s = load_scenario(ROOT / "configs" / f"{name}.yaml")
    return replace(s, run=replace(s.run, duration_s=seconds, settle_time_s=seconds / 2))


def test_mil_recording_has_every_cycle_and_matches_the_summary(tmp_path):
    cfg = tmp_path / "s.yaml"
    cfg.write_text((ROOT / "configs" / "paper_fig5.yaml").read_text()
                   .replace("duration_s: 10.0", "duration_s: 3.0")
                   .replace("settle_time_s: 6.0", "settle_time_s: 1.5"))
    out = tmp_path / "run"
    subprocess.run([sys.executable, "-m", "hil.cli", "mil", str(cfg), "--out", str(out)],
                   cwd=ROOT, check=True, capture_output=True)
    rec = read_recording(out / "recording.rrd")
    for entity in DRIVE_ENTITIES | (MASTER_ENTITIES - {e for e in MASTER_ENTITIES
                                                       if "timing" in e or "received" in e
                                                       or "statusword" in e}):
        assert len(rec[entity]["cycle"]) == 3000, entity
        assert np.array_equal(rec[entity]["cycle"], np.arange(3000)), entity
    assert rec["/controller/theta_f"]["values"].shape == (3000, 12)
    import json

    summary = json.loads((out / "summary.json").read_text())
    phi = rec["/plant/phi"]["values"][:, 0]
    t = rec["/plant/phi"]["sim_time"]
    assert np.abs(phi[t >= 1.5 - 1e-12]).max() == summary["control"]["max_abs_sway_after_settle_rad"]
    m = rec["/plant/payload_mass"]["values"][:, 0]
    assert m.min() == pytest.approx(0.5) and m.max() == pytest.approx(2.0)


def test_hil_recording_is_both_nodes_files_read_together(tmp_path):
    r = run_hil(short("paper_fig4", 1.0), resolve_bus("virtual"), "lockstep", tmp_path)
    files = RunDir(tmp_path).recordings()
    assert [p.name for p in files] == ["drive.rrd", "controller.rrd"]  # not merged
    assert not (tmp_path / "recording.rrd").exists()
    rec = read_recording(files)
    for entity in DRIVE_ENTITIES | MASTER_ENTITIES:
        assert np.array_equal(rec[entity]["cycle"], np.arange(1000)), entity
    x = rec["/plant/x"]["values"][:, 0]
    assert np.array_equal(x, r.signals["x"])
    sent = rec["/controller/force_cmd"]["values"][:, 0]
    assert np.array_equal(sent, r.signals["force_cmd"])
    assert any("OPERATION_ENABLED" in t for t in rec["/events/drive"]["text"])
    # figures recomputed from the recording equal the summary's
    c = r.summary["control"]
    t_rec = rec["/plant/phi"]["sim_time"]
    phi = rec["/plant/phi"]["values"][:, 0]
    assert np.abs(phi[t_rec >= 0.5 - 1e-12]).max() == c["max_abs_sway_after_settle_rad"]
    assert np.abs(rec["/drive/force_applied"]["values"]).max() == c["peak_force_n"]
    err = x - rec["/reference/x_ref"]["values"][:, 0]
    assert abs(err[-1]) == c["final_error_m"]
    lateness = rec["/timing/controller/sync_lateness_us"]["values"][:, 0]
    assert np.percentile(lateness, 99) == r.summary["timing"]["sync_lateness_us"]["p99"]
    import rerun.chunk as rrc

    readers = [rrc.RrdReader(str(p)) for p in files]
    stores = [store for reader in readers for store in reader.recordings()]
    assert {(s.application_id, s.recording_id) for s in stores} == {
        ("crane-hil", stores[0].recording_id)}  # one recording in two files
    assert any(reader.blueprints() for reader in readers), "the default blueprint is in one"


NODE = """
import os, sys, time
from pathlib import Path
from hil.recording.recorder import Recorder
from hil.rundir.schema import DRIVE
from hil.rundir.sink import NodeSink
path, n = Path(sys.argv[1]), int(sys.argv[2])
sink = NodeSink(path.parent, "drive", DRIVE.columns, n)
sink.attach(Recorder(sink.ring, path, "rid-test", "drive", path.parent / "drive_events.jsonl",
                     disk_reserve_bytes=int(sys.argv[4]) if len(sys.argv) > 4 else 2**28))
row = [0.0] * len(DRIVE.columns)
for k in range(n):
    row[0], row[1], row[2] = k, k * 1e-3, 0.5 * k
    sink.record(row)
    if k == 10:
        sink.event(k * 1e-3, k, "watchdog", "test event")
assert "rerun" not in sys.modules, "the loop process must not load Rerun"
print("recorded", flush=True)
if sys.argv[3] == "close":
    sink.close()
else:
    time.sleep(60)  # to be killed
"""


def test_recorder_process_keeps_rerun_out_of_the_loop(tmp_path):
    path = tmp_path / "drive.rrd"
    subprocess.run([sys.executable, "-c", NODE, str(path), "1234", "close"], cwd=ROOT,
                   check=True, timeout=120)
    rec = read_recording(path)
    assert np.array_equal(rec["/plant/x"]["cycle"], np.arange(1234))
    assert np.array_equal(rec["/plant/x"]["values"][:, 0], 0.5 * np.arange(1234))
    assert rec["/events/drive"]["text"] == ["[watchdog] test event"]


def test_recorder_finishes_the_file_when_its_node_is_killed(tmp_path):
    import signal
    import time

    path = tmp_path / "drive.rrd"
    node = subprocess.Popen([sys.executable, "-c", NODE, str(path), "777", "sleep"],
                            cwd=ROOT, stdout=subprocess.PIPE, text=True)
    assert node.stdout.readline().strip() == "recorded"
    node.send_signal(signal.SIGKILL)
    node.wait()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:  # the recorder notices and closes the file
        try:
            rec = read_recording(path)
            if len(rec.get("/plant/x", {}).get("cycle", [])) == 777:
                break
        except Exception:  # noqa: BLE001 - still being written
            pass
        time.sleep(0.2)
    assert np.array_equal(rec["/plant/x"]["cycle"], np.arange(777))
    import rerun.chunk as rrc

    assert rrc.RrdReader(str(path)).recordings()[0].recording_id == "rid-test"
    # the node's own data does not depend on the recording: its writer finished it too
    out = _wait_for_complete_table(tmp_path, "drive")
    assert np.array_equal(out.table["seq"], np.arange(777))


def _wait_for_complete_table(path, node, timeout_s=30.0):
    import time

    from hil.rundir.files import read_node

    deadline = time.monotonic() + timeout_s
    while (out := read_node(path, node)).complete is False and time.monotonic() < deadline:
        time.sleep(0.1)
    assert out.complete, f"{node}.arrow was not closed by its writer"
    return out


def test_recorder_stops_before_the_disk_is_full_and_the_node_data_goes_on(tmp_path):
    import shutil

    path = tmp_path / "drive.rrd"
    free = shutil.disk_usage(tmp_path).free
    proc = subprocess.run([sys.executable, "-c", NODE, str(path), "1500", "close",
                           str(free + 2**30)], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr  # a stop for the disk is no failure
    assert "crane-hil recorder (drive): recording stopped" in proc.stderr
    from hil.rundir.files import read_node

    out = read_node(tmp_path, "drive")
    assert out.complete and np.array_equal(out.table["seq"], np.arange(1500))
    kinds = [e["kind"] for e in out.events]
    assert kinds == ["watchdog", "recording_stopped"]
    assert "below the reserve" in out.events[1]["text"]
    rec = read_recording(path)  # closed properly, and it says why it ends
    assert any(t.startswith("[recorder] recording stopped") for t in rec["/events/drive"]["text"])


def test_rerun_cli_runs_with_analytics_disabled():
    env = rerun_env()
    out = subprocess.run(["rerun", "analytics", "config"], env=env, capture_output=True,
                         text=True, timeout=60,
                         executable=str(Path(sys.executable).with_name("rerun")))
    assert '"analytics_enabled": false' in out.stdout
    assert str(ROOT / ".cache") in out.stdout  # the bench's own config, not the user's


def _web_view(run_dir: Path, port: int, sigint_ignored: bool = False) -> subprocess.Popen:
    """``crane-hil view RUN --web`` on ``port`` (gRPC on the next one) of a short MIL run,
    in a session of its own (``sigint_ignored``: started as a script's background job is,
    with SIGINT ignored)."""
    import signal

    from hil.plant.build import fmu_path

    write_mil(run_dir, run_mil(short("paper_fig3", 0.2), fmu_path()))
    return subprocess.Popen([sys.executable, "-m", "hil.cli", "view", str(run_dir), "--web",
                             "--port", str(port), "--grpc-port", str(port + 1)],
                            cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, start_new_session=True,
                            preexec_fn=(lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
                            if sigint_ignored else None)


def test_view_web_serves_on_loopback_only(tmp_path):
    import socket
    import time

    port = 19000 + os.getpid() % 500
    proc = _web_view(tmp_path, port)
    try:
        assert proc.stdout.readline().startswith(f"web viewer: http://127.0.0.1:{port}/")
        deadline = time.monotonic() + 30
        listening = ""
        while time.monotonic() < deadline:
            listening = subprocess.run(["ss", "-ltnH"], capture_output=True, text=True).stdout
            if f":{port} " in listening and f":{port + 1} " in listening:
                break
            time.sleep(0.2)
        for p in (port, port + 1):  # the web server and the gRPC server
            lines = [ln for ln in listening.splitlines() if f":{p} " in ln]
            assert lines and all("127.0.0.1:" in ln for ln in lines), (p, listening)
        # every socket the view's processes listen on: the proxy, Rerun's web server behind
        # it, the gRPC server
        pids = group_pids(proc.pid)
        ours = [ln.split()[3] for ln in subprocess.run(["ss", "-ltnpH"], capture_output=True,
                                                       text=True).stdout.splitlines()
                if any(f"pid={pid}," in ln for pid in pids)]
        assert len(ours) == 3 and all(a.startswith("127.0.0.1:") for a in ours), ours
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            s.sendall(b"GET / HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n")
            answer = s.recv(1 << 16)
        assert answer.startswith(b"HTTP/1.1 200")
        assert b"\r\nContent-Security-Policy: default-src 'self'; " in answer, answer[:2000]
    finally:
        os.killpg(proc.pid, 9)
        proc.wait()

    def left():
        return [p for p in Path("/proc").glob("[0-9]*/cmdline")
                if str(tmp_path).encode() in _read(p)]

    deadline = time.monotonic() + 10  # (killed at once; reaped when the machine gets to it)
    while left() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not left(), "the viewer left a process running"


@pytest.mark.parametrize("sigint_ignored", [False, True], ids=["", "started-ignoring-sigint"])
def test_view_web_stops_on_ctrl_c_and_leaves_nothing(tmp_path, sigint_ignored):
    import signal
    import socket
    import time

    port = 19500 + os.getpid() % 400 + 2 * sigint_ignored
    proc = _web_view(tmp_path, port, sigint_ignored)
    try:
        assert proc.stdout.readline().startswith(f"web viewer: http://127.0.0.1:{port}/")
        assert len(group_pids(proc.pid)) >= 3  # us, the rerun wrapper, the rerun binary
        # a browser tab still open: a kept-alive connection to the proxy, idle
        tab = socket.create_connection(("127.0.0.1", port), timeout=10)
        tab.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        assert tab.recv(12) == b"HTTP/1.1 200"
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        assert proc.wait(timeout=20) == 0
        tab.close()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, 9)
            proc.wait()
    deadline = time.monotonic() + 10
    while group_pids(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not group_pids(proc.pid), "Ctrl-C left a process of the viewer running"
    with pytest.raises(OSError):  # nobody listens on the viewer's port any more
        socket.create_connection(("127.0.0.1", port), timeout=1).close()


def test_view_web_says_in_one_line_which_port_is_taken(tmp_path):
    import socket

    from hil.plant.build import fmu_path

    write_mil(tmp_path, run_mil(short("paper_fig3", 0.2), fmu_path()))
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        for flag, other, says in (("--port", "--grpc-port", f"127.0.0.1:{port}: "),
                                  ("--grpc-port", "--port", "rerun exited with code 1")):
            out = subprocess.run([sys.executable, "-m", "hil.cli", "view", str(tmp_path),
                                  "--web", flag, str(port), other, "0"], cwd=ROOT,
                                 capture_output=True, text=True, timeout=60)
            assert out.returncode == 1 and out.stdout == "", (flag, out)
            last = out.stderr.splitlines()[-1]
            assert last.startswith("error: ") and says in last, (flag, out.stderr)
    left = [p for p in Path("/proc").glob("[0-9]*/cmdline")
            if str(tmp_path).encode() in _read(p)]
    assert not left, "the viewer left a process running"


def group_pids(pgid: int) -> list[int]:
    """The live processes (not zombies) of process group ``pgid``."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        fields = _read(stat).rsplit(b")", 1)[-1].split()
        if len(fields) > 2 and fields[0] != b"Z" and int(fields[2]) == pgid:
            out.append(int(stat.parent.name))
    return out


def _read(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError:
        return b""


import os  # noqa: E402


OVERRUN = """
import sys
from pathlib import Path
from hil.errors import CraneHilError
from hil.recording.recorder import Recorder
from hil.rundir.schema import DRIVE
from hil.rundir.sink import NodeSink
path, n = Path(sys.argv[1]), int(sys.argv[2])
sink = NodeSink(path.parent, "drive", DRIVE.columns, n, capacity=256)
sink.attach(Recorder(sink.ring, path, "rid-test", "drive", path.parent / "drive_events.jsonl"))
row = [0.0] * len(DRIVE.columns)
for k in range(n):  # at once: the consumers are still starting (Rerun's import: ~0.5 s)
    row[0], row[1] = k, k * 1e-3
    sink.record(row)
try:
    sink.close()
except CraneHilError as exc:
    print(exc)
    sys.exit(1)
"""


def test_a_recorder_that_lost_rows_fails_the_node(tmp_path):
    """3,000 rows into a ring of 256 before the consumers have started: they lose most of
    them, and the recorder's loss fails the node's sink too (it said so only inside the
    recording before), with the count in the node's events."""
    path = tmp_path / "drive.rrd"
    proc = subprocess.run([sys.executable, "-c", OVERRUN, str(path), "3000"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    from hil.rundir.files import read_node

    events = read_node(tmp_path, "drive").events
    assert proc.returncode == 1, proc.stderr
    assert "the drive recorder lost rows the node overwrote before it read them" in proc.stdout
    (lost,) = [e for e in events if e["kind"] == "recording_lost"]
    assert lost["text"].startswith("the recorder lost ") and "ring overrun" in lost["text"]
    assert 0 < int(lost["text"].split()[3]) <= 3000 - 255  # (the oldest left may be torn)
