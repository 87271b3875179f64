"""The web viewer's proxy alone, in front of a tiny local HTTP server: it forwards, adds the
Content-Security-Policy with the page's inline scripts by hash, drops preconnect hints,
streams large bodies with the right length, and closes cleanly."""

from __future__ import annotations

import base64
import hashlib
import http.client
import http.server
import socket
import threading
import time

import pytest

from hil.errors import RecordingError
from hil.recording.webproxy import WebProxy, content_security_policy, inline_scripts, \
    script_hash, without_connection_hints

GRPC_PORT = 9876
SCRIPTS = [b"\n  delete WebAssembly.instantiateStreaming;\n",
           "\n  console.debug('loading wasm\u2026');\n".encode()]
PAGE = (b'<!doctype html>\n<html><head>\n'
        b'<link rel="icon" href="favicon.ico" />\n'
        b'<link rel="preconnect" href="https://fonts.googleapis.com" />\n'
        b"<link rel='dns-prefetch' href='//tel.rerun.io'>\n"
        b'<link\n  href="https://fonts.googleapis.com/css2?family=Inter"\n  rel="stylesheet"\n/>\n'
        b'<link crossorigin rel=preconnect href="https://fonts.gstatic.com">\n'
        b"</head><body>\n<script>" + SCRIPTS[0] + b"</script>\n"
        b'<script src="re_viewer.js"></script>\n'
        b'<script type="text/javascript">' + SCRIPTS[1] + b"</script>\n</body></html>\n")
SERVED_PAGE = (b'<!doctype html>\n<html><head>\n'
               b'<link rel="icon" href="favicon.ico" />\n\n\n'
               b'<link\n  href="https://fonts.googleapis.com/css2?family=Inter"\n'
               b'  rel="stylesheet"\n/>\n\n'
               + PAGE[PAGE.index(b"</head>"):])
BIG = bytes(range(256)) * (3 << 16)  # 48 MiB, about the size of Rerun 0.41's wasm
CHUNKED_BYTES = 5_000_003


def sha256_b64(text: bytes) -> str:
    return base64.b64encode(hashlib.sha256(text).digest()).decode()


class Upstream(http.server.BaseHTTPRequestHandler):
    """Rerun's web server, small: the page (with a policy of its own, to be replaced), a
    large file with Content-Length, a chunked one, 404 for the rest. Records what it got."""

    protocol_version = "HTTP/1.1"
    seen: list[tuple[str, str, dict]] = []

    def do_GET(self):
        Upstream.seen.append((self.command, self.path, dict(self.headers)))
        if self.path.startswith("/?"):
            self._send(200, "text/html", PAGE, [("Content-Security-Policy", "default-src *"),
                                                ("Link", "<https://x.example>; rel=preconnect")])
        elif self.path == "/big.bin":
            self._send(200, "application/wasm", BIG, [("rerun-final-length", str(len(BIG)))])
        elif self.path == "/chunked.bin":
            self.send_response(200)
            self.send_header("Content-Type", "application/octet-stream")
            self.send_header("Transfer-Encoding", "chunked")
            self.end_headers()
            for i in range(0, CHUNKED_BYTES, 70_001):
                piece = chunked_body()[i:i + 70_001]
                self.wfile.write(b"%x\r\n%s\r\n" % (len(piece), piece))
            self.wfile.write(b"0\r\n\r\n")
        else:
            self._send(404, "text/plain", b"no such file", [])

    def _send(self, status, kind, body, extra):
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        for k, v in extra:
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args):
        pass


def chunked_body() -> bytes:
    return (b"0123456789abcdef" * (CHUNKED_BYTES // 16 + 1))[:CHUNKED_BYTES]


@pytest.fixture
def upstream():
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Upstream)
    thread = threading.Thread(target=server.serve_forever, args=(0.05,), daemon=True)
    thread.start()
    Upstream.seen = []
    yield server.server_address[1]
    server.shutdown()
    server.server_close()
    thread.join()


def threads_left(before: set, timeout: float = 2.0) -> list[threading.Thread]:
    """Threads started since ``before`` still running after ``timeout`` s (the upstream
    server's own end a moment after the proxy closed its connection)."""
    deadline = time.monotonic() + timeout
    while (left := [t for t in set(threading.enumerate()) - before if t.is_alive()]) and \
            time.monotonic() < deadline:
        time.sleep(0.02)
    return left


@pytest.fixture
def proxy(upstream):
    before = set(threading.enumerate())
    with WebProxy(0, upstream, GRPC_PORT).start() as p:
        yield p
    assert not threads_left(before), "the proxy left threads running"


def get(port: int, path: str, method: str = "GET", headers: dict | None = None):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    conn.request(method, path, headers=headers or {})
    resp = conn.getresponse()
    body = resp.read()
    conn.close()
    return resp, body


def test_the_policy_allows_self_the_grpc_server_and_the_page_scripts_by_hash():
    hashes = [f"'sha256-{sha256_b64(s)}'" for s in SCRIPTS]
    assert content_security_policy(GRPC_PORT, tuple(SCRIPTS)) == (
        "default-src 'self'; "
        f"script-src 'self' 'wasm-unsafe-eval' {hashes[0]} {hashes[1]}; "
        "connect-src 'self' http://127.0.0.1:9876; "
        "style-src 'self' 'unsafe-inline'")
    assert inline_scripts(PAGE) == tuple(SCRIPTS)  # not the one with src
    # a browser hashes the text after the HTML parser made every line end LF
    assert script_hash(b"a\r\nb\rc\n") == "sha256-" + sha256_b64(b"a\nb\nc\n")
    assert without_connection_hints(PAGE) == SERVED_PAGE


def test_page_is_forwarded_with_the_policy_and_without_preconnects(proxy, upstream):
    resp, body = get(proxy.port, "/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy",
                     headers={"Accept-Encoding": "gzip, br", "X-Asked": "yes"})
    assert resp.status == 200 and body == SERVED_PAGE
    assert resp.getheader("Content-Length") == str(len(SERVED_PAGE))
    assert resp.headers.get_all("Content-Security-Policy") == [
        content_security_policy(GRPC_PORT, tuple(SCRIPTS))]  # Rerun's own is replaced
    assert resp.getheader("X-DNS-Prefetch-Control") == "off"
    assert resp.getheader("Link") is None  # a Link header can preconnect too
    method, path, headers = Upstream.seen[-1]
    assert (method, path) == ("GET", "/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy")
    assert headers["X-Asked"] == "yes" and headers["Accept-Encoding"] == "identity"
    assert headers["Host"] == f"127.0.0.1:{upstream}"

    head, empty = get(proxy.port, "/?x", method="HEAD")  # the same headers, no body
    assert head.status == 200 and empty == b""
    assert [h for h in head.getheaders() if h[0] != "Date"] == \
        [h for h in resp.getheaders() if h[0] != "Date"]


def test_large_and_chunked_bodies_are_streamed_whole(proxy):
    resp, body = get(proxy.port, "/big.bin")
    assert resp.status == 200 and body == BIG
    assert resp.getheader("Content-Length") == str(len(BIG))
    assert resp.getheader("rerun-final-length") == str(len(BIG))
    assert resp.getheader("Content-Security-Policy") == content_security_policy(GRPC_PORT)

    resp, body = get(proxy.port, "/chunked.bin")
    assert resp.status == 200 and body == chunked_body()
    assert resp.getheader("Transfer-Encoding") == "chunked"
    assert resp.getheader("Content-Length") is None

    head, empty = get(proxy.port, "/big.bin", method="HEAD")
    assert head.getheader("Content-Length") == str(len(BIG)) and empty == b""

    # an HTTP/1.0 client gets the chunked body until the connection closes
    with socket.create_connection(("127.0.0.1", proxy.port), timeout=30) as s:
        s.sendall(b"GET /chunked.bin HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n")
        raw = b""
        while piece := s.recv(1 << 16):
            raw += piece
    head_raw, _, body = raw.partition(b"\r\n\r\n")
    assert head_raw.startswith(b"HTTP/1.1 200") and b"chunked" not in head_raw.lower()
    assert body == chunked_body()


def test_one_connection_carries_several_requests_and_errors_pass_through(proxy):
    conn = http.client.HTTPConnection("127.0.0.1", proxy.port, timeout=30)
    try:
        for path, status in (("/?a", 200), ("/missing", 404), ("/chunked.bin", 200),
                             ("/?b", 200)):
            conn.request("GET", path)
            resp = conn.getresponse()
            resp.read()
            assert resp.status == status, path
    finally:
        conn.close()
    resp, body = get(proxy.port, "http://example.com/")  # absolute URL: not a forward proxy
    assert resp.status == 400
    resp, _ = get(proxy.port, "/", method="POST")
    assert resp.status == 501


def test_without_rerun_the_proxy_answers_bad_gateway():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        nobody = s.getsockname()[1]
    with WebProxy(0, nobody, GRPC_PORT).start() as p:
        resp, body = get(p.port, "/")
    assert resp.status == 502 and f"127.0.0.1:{nobody}".encode() in body


def test_a_port_in_use_is_a_recording_error(proxy, upstream):
    with pytest.raises(RecordingError, match=f"127.0.0.1:{proxy.port}"):
        WebProxy(proxy.port, upstream, GRPC_PORT)


def test_close_ends_open_connections_and_frees_the_port(upstream):
    before = set(threading.enumerate())
    p = WebProxy(0, upstream, GRPC_PORT).start()
    port = p.port
    idle = socket.create_connection(("127.0.0.1", port), timeout=10)  # a browser's keep-alive
    idle.sendall(b"GET /?a HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    assert idle.recv(12) == b"HTTP/1.1 200"
    t0 = time.monotonic()
    p.close()
    assert time.monotonic() - t0 < 5
    idle.settimeout(5)
    while idle.recv(1 << 16):  # the rest of the answer, then the end of the connection
        pass
    idle.close()
    assert not threads_left(before), "the proxy left threads running"
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=1).close()
