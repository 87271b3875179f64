"""``crane-hil view``: a run's recording in the Rerun viewer, served on 127.0.0.1 only."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path
from urllib.parse import quote

from hil.errors import RecordingError
from hil.recording.rrd import rerun_cli, rerun_env
from hil.rundir.schema import RunDir


def view(run_dir: Path, web: bool, web_port: int = 9090, grpc_port: int = 9876) -> int:
    """Opens DIR/recording.rrd in the Rerun viewer: native where a display exists, else (or
    with ``web``) the web viewer served on 127.0.0.1 only (Rerun's default is every
    interface). Blocks until Ctrl-C.

    The web viewer page shows the recording only when told where the gRPC server is
    (``?url=rerun+http://127.0.0.1:GRPC/proxy``; without it, Rerun's welcome page): the
    printed address carries it. Rerun's own address says ``localhost``, which fails in a
    browser that only lets 127.0.0.1 through (tests/test_viewer_browser.py). Without a
    display, ``--serve-web`` instead of ``--web-viewer``: Rerun would otherwise run
    xdg-open, i.e. whatever browser is installed (a text browser, or Chromium as root)."""
    path = RunDir(run_dir).recording
    if not path.exists():
        raise RecordingError(f"{path} does not exist (run `crane-hil run` or `crane-hil mil` "
                            "with --out pointing there first)")
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    cmd = [rerun_cli(), str(path)]
    if web or not has_display:
        cmd += ["--web-viewer" if has_display else "--serve-web", "--bind", "127.0.0.1",
                "--web-viewer-port", str(web_port), "--port", str(grpc_port)]
        source = quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
        print(f"web viewer: http://127.0.0.1:{web_port}/?url={source}\n"
              f"  (serving {path}, gRPC on 127.0.0.1:{grpc_port}; Ctrl-C to stop)", flush=True)
    # `rerun` is a Python wrapper around the real binary. Both stay in our process group, so
    # Ctrl-C (SIGINT to the group) or a kill of the group stops the binary as well.
    proc = subprocess.Popen(cmd, env=rerun_env())
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        proc.wait()
        return 0
