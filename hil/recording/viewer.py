"""``crane-hil view``: a run's recording in the Rerun viewer, served on 127.0.0.1 only."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
import webbrowser
from pathlib import Path
from urllib.parse import quote

from hil.errors import RecordingError
from hil.recording.rrd import rerun_cli, rerun_env
from hil.recording.webproxy import WebProxy
from hil.rundir.schema import NODES, RunDir

RERUN_START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 10.0


def view(run_dir: Path, web: bool, web_port: int = 9090, grpc_port: int = 9876) -> int:
    """Opens the run's recording in the Rerun viewer: native where a display exists, else (or
    with ``web``) the web viewer served on 127.0.0.1 only (Rerun's default is every
    interface). Blocks until Ctrl-C. A HIL run's recording is its nodes' files, given to
    Rerun together: one recording id, so the viewer shows them as one recording.

    The web viewer page is served through ``WebProxy`` on ``web_port``: it adds a
    Content-Security-Policy, so the browser refuses every request of the page that is not to
    127.0.0.1 (fonts, release check, analytics). Rerun's own web server listens on a free port
    of 127.0.0.1 behind it. The page shows the recording only when told where the gRPC server
    is (``?url=rerun+http://127.0.0.1:GRPC/proxy``; without it, Rerun's welcome page): the
    printed address carries it. Rerun's own address says ``localhost``, which fails in a
    browser that only lets 127.0.0.1 through (tests/test_viewer_browser.py). Rerun is started
    with ``--serve-web``, never ``--web-viewer``: that would open a browser at Rerun's own
    port, past the proxy. With a display, ``webbrowser`` opens the printed address instead."""
    rd = RunDir(run_dir)
    files = rd.recordings()
    if not files:
        names = ", ".join(p.name for p in (rd.recording, *map(rd.node_recording, NODES)))
        raise RecordingError(f"{rd.path} holds no recording (none of {names}): run "
                             "`crane-hil run` or `crane-hil mil` with --out pointing there first")
    paths = [str(p) for p in files]
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if not web and has_display:
        return _run(_rerun([rerun_cli(), *paths]))
    with WebProxy(web_port, _free_port(), grpc_port) as proxy:  # fails early if the port is taken
        cmd = [rerun_cli(), *paths, "--serve-web", "--bind", "127.0.0.1",
               "--web-viewer-port", str(proxy.upstream_port), "--port", str(grpc_port)]
        proc = _rerun(cmd)
        return _run(proc, lambda: _serve(proxy, proc, ", ".join(p.name for p in files),
                                          grpc_port, has_display))


def _serve(proxy: WebProxy, proc: subprocess.Popen, names: str, grpc_port: int,
           open_browser: bool) -> None:
    """Once Rerun's web server answers: the proxy in front of it, its address printed (and
    opened with a display)."""
    _wait_listening(proxy.upstream_port, proc)
    proxy.start()
    source = quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
    url = f"http://127.0.0.1:{proxy.port}/?url={source}"
    print(f"web viewer: {url}\n"
          f"  (serving {names}, gRPC on 127.0.0.1:{grpc_port}; the page reaches nothing but "
          "127.0.0.1; Ctrl-C to stop)", flush=True)
    if open_browser:
        webbrowser.open(url)


def _rerun(cmd: list[str]) -> subprocess.Popen:
    """The viewer stops on Ctrl-C even when started with SIGINT ignored (a background job of
    a script inherits that; Python then raises no KeyboardInterrupt): Ctrl-C is ours again,
    and Rerun starts with the default action (the child would inherit the ignored signal)."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    return subprocess.Popen(cmd, env=rerun_env(),
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _run(proc: subprocess.Popen, before=lambda: None) -> int:
    """Calls ``before`` and waits for ``proc``; stops it on Ctrl-C or an error.

    `rerun` is a Python wrapper around the real binary. Both stay in our process group, so
    Ctrl-C (SIGINT to the group) or a kill of the group stops the binary as well. Stopped by
    us, the wrapper gets SIGINT: on SIGTERM it would die and leave the binary running, on
    SIGINT it kills the binary first."""
    try:
        before()
        return proc.wait()
    except KeyboardInterrupt:
        return 0
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
        proc.wait()


def _free_port() -> int:
    """A port of 127.0.0.1 nobody listens on now, for Rerun's own web server (it has to be
    named on Rerun's command line: Rerun does not say which port 0 gave it)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, proc: subprocess.Popen) -> None:
    """Until Rerun's web server accepts connections on 127.0.0.1:``port``, so that the
    printed address works at once."""
    deadline = time.monotonic() + RERUN_START_TIMEOUT_S
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                return
        except OSError:
            pass
        if proc.poll() is not None:
            raise RecordingError(f"rerun exited with code {proc.returncode} before serving the "
                                 f"web viewer on 127.0.0.1:{port}")
        if time.monotonic() > deadline:
            raise RecordingError(f"rerun did not serve the web viewer on 127.0.0.1:{port} "
                                 f"within {RERUN_START_TIMEOUT_S:.0f} s")
        time.sleep(0.05)
