"""The web viewer in a real browser: `crane-hil view --web` of a short MIL run, opened in
headless Chromium at the address it prints, renders the default blueprint's plots.

Two ways:

- Offline: every request that is not to 127.0.0.1 goes to a proxy on the discard port
  (nothing listens there, so it fails), no host name resolves, and background services are
  off. Its net log is checked afterwards: every TCP connection it attempted was to 127.0.0.1
  and it sent no UDP datagram anywhere else. (It still ``connect()``s a UDP socket to
  2001:4860:4860::8888, its IPv6 reachability probe: that only asks the kernel for a route,
  nothing is sent.)
- As an ordinary browser: no proxy, names resolve, so the page could reach whatever it asks
  for. The viewer page asks for fonts.googleapis.com, api.github.com for an update check,
  app.rerun.io for its examples and tel.rerun.io for its analytics (`rerun analytics
  disable` does not cover them); `crane-hil view` serves it through a proxy that adds a
  Content-Security-Policy and drops the page's preconnect hints, so Chromium refuses each
  of them before the network. The test records every refusal in the page
  (``securitypolicyviolation``) and checks in the net log that the page's network partition
  (top-frame site http://127.0.0.1) asked for no URL, host name or socket anywhere else, and
  that no host the browser refused appears anywhere in the log, not even as a DNS lookup.
  Chromium itself still asks Google services in this mode, in partitions of their own:
  that is the browser, not the page (the offline test keeps those on the machine too).

WebGL runs on SwiftShader, Chromium's CPU renderer, so no GPU is needed; the viewer shows
"Software rasterizer" and takes 10-20 s to come up (30-100 s on a busy 2-core machine, hence
a 120 s timeout). Chromium is driven over the DevTools protocol on a pipe
(``--remote-debugging-pipe``: no port, no websocket client needed).

Needs Debian's ``chromium`` (``.ci/install-browser.sh``); skipped without it.
"""

from __future__ import annotations

import base64
import io
import ipaddress
import json
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import NamedTuple
from urllib.parse import urlsplit

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium is not installed (Debian: apt-get install chromium, "
                             "or .ci/install-browser.sh as root)")

# Chromium's own background services off, as far as flags go. Autofill asks Google about
# the page's forms in the page's own network partition, which would look like the page's.
QUIET_FLAGS = [
    "--disable-features=AutofillServerCommunication,OptimizationHintsFetching,"
    "OptimizationGuideModelDownloading,NetworkTimeServiceQuerying",
    "--disable-quic", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--disable-domain-reliability", "--disable-client-side-phishing-detection",
    "--disable-default-apps", "--disable-extensions", "--disable-breakpad", "--no-pings",
    "--no-first-run", "--no-default-browser-check", "--metrics-recording-only",
]
# Nothing but 127.0.0.1: a proxy on the discard port for everything else, no name resolves.
OFFLINE_FLAGS = [
    "--proxy-server=127.0.0.1:9", "--proxy-bypass-list=127.0.0.1",
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
    "--force-webrtc-ip-handling-policy=disable_non_proxied_udp", *QUIET_FLAGS,
]
# WebGL2 on SwiftShader (CPU), whatever GPU the machine has; headless, as root.
RENDER_FLAGS = [
    "--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-dev-shm-usage", "--hide-scrollbars", "--force-device-scale-factor=1",
]
WIDTH, HEIGHT = 1400, 900
WATCH_POLICY = """window.__refused = [];
document.addEventListener("securitypolicyviolation",
                          e => window.__refused.push([e.effectiveDirective, e.blockedURI]));"""


class DevTools:
    """Chromium driven over the DevTools protocol on a pipe: JSON messages separated by NUL,
    commands on its fd 3, answers and events on its fd 4."""

    def __init__(self, args: list[str], log: Path, home: Path):
        cmd_r, self._w = os.pipe()
        self._r, res_w = os.pipe()
        # the child's fd 3 and 4; copies first, as a pipe may itself be fd 3 or 4
        cr, rw = os.dup(cmd_r), os.dup(res_w)

        def fds() -> None:
            os.dup2(cr, 3)
            os.dup2(rw, 4)

        # its crash database, dconf and NSS files there, not in the user's home
        env = dict(os.environ, HOME=str(home), XDG_CONFIG_HOME=str(home / ".config"),
                   XDG_CACHE_HOME=str(home / ".cache"), XDG_DATA_HOME=str(home / ".local"))
        home.mkdir(parents=True, exist_ok=True)
        with open(log, "wb") as out:
            self.proc = subprocess.Popen([*args, "--remote-debugging-pipe"], preexec_fn=fds,
                                         close_fds=False, env=env, stdin=subprocess.DEVNULL,
                                         stdout=out, stderr=subprocess.STDOUT,
                                         start_new_session=True)
        for fd in (cmd_r, res_w, cr, rw):
            os.close(fd)
        self._buf = b""
        self._id = 0

    def send(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float = 30.0) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            while b"\0" in self._buf:
                raw, self._buf = self._buf.split(b"\0", 1)
                answer = json.loads(raw)
                if answer.get("id") == self._id:
                    if "error" in answer:
                        raise RuntimeError(f"{method}: {answer['error']}")
                    return answer["result"]
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"{method}: no answer from chromium in {timeout} s")
            if select.select([self._r], [], [], left)[0]:
                chunk = os.read(self._r, 1 << 20)
                if not chunk:
                    raise EOFError(f"{method}: chromium closed the pipe")
                self._buf += chunk

    def open_page(self, url: str) -> str:
        """A new tab at URL that records every request the page's Content-Security-Policy
        refuses (``refused``); DevTools scripts run whatever the policy says."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})[
            "sessionId"]
        self.send("Emulation.setDeviceMetricsOverride", {"width": WIDTH, "height": HEIGHT,
                                                         "deviceScaleFactor": 1,
                                                         "mobile": False}, session)
        self.send("Page.enable", {}, session)  # else the script below is not run
        self.send("Page.addScriptToEvaluateOnNewDocument", {"source": WATCH_POLICY}, session)
        self.send("Page.navigate", {"url": url}, session)
        return session

    def refused(self, session: str) -> list[list[str]]:
        """[directive, URL] of every request the page's policy refused so far."""
        answer = self.send("Runtime.evaluate", {"expression": "JSON.stringify(window.__refused"
                                                              " || [])", "returnByValue": True},
                           session)
        return json.loads(answer["result"]["value"])

    def screenshot(self, session: str) -> bytes:
        return base64.b64decode(self.send("Page.captureScreenshot", {"format": "png"}, session,
                                          timeout=60)["data"])

    def close(self) -> None:
        """Browser.close (so that the net log is complete), then the process group."""
        try:
            if self.proc.poll() is None:
                self.send("Browser.close", timeout=10)
        except (OSError, EOFError, TimeoutError, RuntimeError):
            pass
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)  # renderers, GPU process, crashpad
        except ProcessLookupError:
            pass
        self.proc.wait()
        os.close(self._w)
        os.close(self._r)


def chromium_args(user_data_dir: Path, net_log: Path | None = None,
                  offline: bool = True) -> list[str]:
    args = [CHROMIUM, *RENDER_FLAGS, *(OFFLINE_FLAGS if offline else QUIET_FLAGS),
            f"--user-data-dir={user_data_dir}", f"--window-size={WIDTH},{HEIGHT}"]
    if net_log is not None:
        args.append(f"--log-net-log={net_log}")
    return args


def colour_stats(png: bytes) -> dict:
    """Pixel std, distinct colours (8 levels a channel) and how many of 12 hue bins hold more
    than 200 saturated pixels. The loading screen is dark grey with white text (0 hues), the
    welcome page (no recording) has a blue button and an orange badge (2); the blueprint's
    plots draw lines and legends in many colours (8 here)."""
    import matplotlib.image as mpimg

    rgb = mpimg.imread(io.BytesIO(png), format="png")[..., :3].astype(np.float64)
    q = (rgb * 7.999).astype(int)
    distinct = len(np.unique(q[..., 0] * 64 + q[..., 1] * 8 + q[..., 2]))
    mx, mn = rgb.max(-1), rgb.min(-1)
    sat = mx - mn > 60 / 255
    px, hi, d = rgb[sat], mx[sat], (mx - mn)[sat]
    r, g, b = px[:, 0], px[:, 1], px[:, 2]
    hue = np.where(hi == r, ((g - b) / d) % 6, np.where(hi == g, (b - r) / d + 2,
                                                       (r - g) / d + 4)) / 6
    bins = np.bincount((hue * 12).astype(int) % 12, minlength=12)
    return {"std": float(rgb.std()), "distinct": distinct, "saturated": int(sat.sum()),
            "hues": int((bins > 200).sum())}


def shows_plots(stats: dict) -> bool:
    return stats["hues"] >= 5 and stats["saturated"] >= 3000 and stats["distinct"] >= 60


def read_net_log(path: Path) -> dict:
    text = path.read_text()
    try:
        return json.loads(text)
    except ValueError:  # chromium did not get to finish the file
        return json.loads(text.rstrip().rstrip(",") + "]}")


def outside_contacts(net_log: dict) -> tuple[list[str], list[str]]:
    """(addresses of every TCP connection attempt, non-loopback addresses UDP datagrams were
    sent to) from a Chromium net log."""
    names = {v: k for k, v in net_log["constants"]["logEventTypes"].items()}
    tcp, udp_peer, udp_sent = [], {}, set()
    for e in net_log["events"]:
        kind, params, src = names.get(e["type"]), e.get("params") or {}, e["source"]["id"]
        if kind == "TCP_CONNECT_ATTEMPT" and "address" in params:
            tcp.append(params["address"])
        elif kind == "UDP_CONNECT" and "address" in params:
            udp_peer[src] = params["address"]
        elif kind == "UDP_BYTES_SENT":
            udp_sent.add(params.get("address") or src)
    udp = {udp_peer.get(a, "?") if isinstance(a, int) else a for a in udp_sent}
    return tcp, sorted(a for a in udp if not is_loopback(a))


PAGE_SITE = "http://127.0.0.1"


def page_contacts(net_log: dict) -> list[str]:
    """Every URL, host or socket group that the page's network partition (top-frame site
    http://127.0.0.1) asked for, from a Chromium net log: URL requests (``url`` with a
    ``network_isolation_key``), host resolutions, also the speculative ones a preconnect
    starts (``host`` with a ``network_anonymization_key``), and socket groups (``group_id``,
    ``[flags/]URL <key>``). Chromium's own requests have other partitions, or none."""
    out = []
    for e in net_log["events"]:
        p = e.get("params") or {}
        if "url" in p and _site(p.get("network_isolation_key")) == PAGE_SITE:
            out.append(p["url"])
        elif "host" in p and _site(p.get("network_anonymization_key")) == PAGE_SITE:
            out.append(p["host"])
        elif isinstance(p.get("group_id"), str):
            target, _, key = p["group_id"].partition(" <")
            if _site(key.rstrip(">")) == PAGE_SITE:
                out.append(target[target.index("/") + 1:] if "/" in target.split("://")[0]
                           else target)
    return out


def _site(key: object) -> str | None:
    """The top-frame site of a net-log partition key ("SITE FRAME_SITE", "SITE same_site")."""
    return key.split()[0] if isinstance(key, str) and key.strip() else None


def is_loopback(address: str) -> bool:
    host = address.rsplit(":", 1)[0].strip("[]")
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_listening(port: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                return
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


class Rendered(NamedTuple):
    png: bytes
    stats: dict  # colour_stats of png
    took_s: float  # until the plots showed, or the timeout
    refused: list[list[str]]  # [directive, URL] the page's policy refused


def render(url: str, workdir: Path, timeout: float = 60.0, settle: float = 0.0,
           net_log: Path | None = None, offline: bool = True) -> Rendered:
    """Opens URL in headless Chromium (offline, or as an ordinary browser) and takes a
    screenshot every 2 s until the plots show (then waits ``settle`` s more and takes the
    final one) or ``timeout`` s pass."""
    browser = DevTools(chromium_args(workdir / "profile", net_log, offline),
                       workdir / "chromium.log", workdir / "home")
    t0 = time.monotonic()
    try:
        session = browser.open_page(url)
        while True:
            time.sleep(2)
            png = browser.screenshot(session)
            stats = colour_stats(png)
            elapsed = time.monotonic() - t0
            if shows_plots(stats) or elapsed > timeout:
                break
        if settle and shows_plots(stats):
            time.sleep(settle)
            png = browser.screenshot(session)
            stats = colour_stats(png)
        return Rendered(png, stats, elapsed, browser.refused(session))
    finally:
        browser.close()


def start_view(run_dir: Path, web_port: int, grpc_port: int) -> tuple[subprocess.Popen, str]:
    """`crane-hil view RUN_DIR --web` in its own process group; returns it and the address it
    printed. BROWSER=true: should Rerun open a browser (with a display), it opens none."""
    env = dict(os.environ, BROWSER=shutil.which("true") or "/bin/true")
    proc = subprocess.Popen([sys.executable, "-m", "hil.cli", "view", str(run_dir), "--web",
                             "--port", str(web_port), "--grpc-port", str(grpc_port)],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, start_new_session=True)
    first = proc.stdout.readline()
    return proc, first


def stop(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A short MIL run with its recording."""
    tmp = tmp_path_factory.mktemp("viewer_run")
    config = tmp / "short.yaml"
    config.write_text("name: viewer_browser\nrun: {duration_s: 1.0, settle_time_s: 0.5}\n")
    out = tmp / "run"
    subprocess.run([sys.executable, "-m", "hil.cli", "mil", str(config), "--out", str(out)],
                   cwd=ROOT, check=True, capture_output=True, timeout=120)
    assert (out / "recording.rrd").stat().st_size > 0
    return out


def open_view(run_dir: Path, tmp_path: Path, offline: bool) -> tuple[Rendered, Path, int]:
    """`crane-hil view --web` rendered in Chromium: (what it showed, the net log, web port)."""
    web_port, grpc_port = free_port(), free_port()
    while grpc_port == web_port:
        grpc_port = free_port()
    view, first = start_view(run_dir, web_port, grpc_port)
    try:
        assert first.startswith(f"web viewer: http://127.0.0.1:{web_port}/"), first
        url = first.split()[2]
        assert url == (f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A"
                       f"{grpc_port}%2Fproxy"), first
        wait_listening(web_port, 30)
        wait_listening(grpc_port, 30)

        net_log = tmp_path / "netlog.json"
        shown = render(url, tmp_path, timeout=120, net_log=net_log, offline=offline)
        (tmp_path / "viewer.png").write_bytes(shown.png)
    finally:
        stop(view)
    # not blank, not the loading screen, not Rerun's welcome page: the plots, in colour
    shot = str(tmp_path / "viewer.png")
    assert shown.stats["std"] > 0.05 and shown.stats["distinct"] >= 60, (shown.stats, shot)
    assert shows_plots(shown.stats), (f"no plots after {shown.took_s:.0f} s", shown.stats, shot)
    return shown, net_log, web_port


def test_web_viewer_renders_the_recording_offline(run_dir, tmp_path):
    _, net_log, web_port = open_view(run_dir, tmp_path, offline=True)

    tcp, udp = outside_contacts(read_net_log(net_log))
    assert any(a == f"127.0.0.1:{web_port}" for a in tcp), tcp  # the log saw the viewer
    assert all(is_loopback(a) for a in tcp), f"TCP connection attempts off 127.0.0.1: {tcp}"
    assert not udp, f"UDP datagrams sent off this machine: {udp}"


def test_web_viewer_page_reaches_nothing_but_loopback_in_an_ordinary_browser(run_dir, tmp_path):
    shown, net_log, web_port = open_view(run_dir, tmp_path, offline=False)

    # the page asked for outside hosts, and the browser refused every one of them; it refused
    # nothing on 127.0.0.1 (the policy lets through all the viewer needs) and no inline
    # script, style or wasm compilation (blocked URI "inline", "eval", "wasm-eval")
    assert shown.refused, "the page asked for nothing outside: is this still Rerun 0.41's?"
    assert all(urlsplit(u).scheme in ("http", "https") and urlsplit(u).hostname != "127.0.0.1"
               for _, u in shown.refused), shown.refused
    log = read_net_log(net_log)
    contacts = page_contacts(log)
    assert any(u == f"http://127.0.0.1:{web_port}/re_viewer_bg.wasm" for u in contacts), \
        contacts  # the log saw the page's own requests, with its partition
    outside = sorted({u for u in contacts if urlsplit(u).hostname != "127.0.0.1"})
    assert not outside, f"the page asked for more than 127.0.0.1: {outside}"
    # not even as a DNS lookup, whatever the partition
    text = json.dumps(log["events"])
    named = sorted({h for _, u in shown.refused if (h := urlsplit(u).hostname) in text})
    assert not named, f"hosts the policy refused still appear in the net log: {named}"
