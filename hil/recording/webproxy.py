"""A local HTTP proxy in front of Rerun's web viewer server: the page it serves carries a
Content-Security-Policy, so the browser itself refuses every request that is not to 127.0.0.1.

Rerun 0.41's page asks for Google fonts (a stylesheet and two preconnects in its HTML), and
its wasm asks api.github.com (release check), app.rerun.io (examples) and tel.rerun.io (page
analytics); ``rerun analytics disable`` covers none of them. Rerun's server sets no policy,
hence a proxy. It forwards GET and HEAD to Rerun's server on 127.0.0.1 and adds the policy
to every response (a document's is the one that counts). The policy allows what the viewer
needs to render and nothing else:

- scripts from 'self', the page's two inline scripts by their SHA-256 (computed from the page
  as served, so a Rerun upgrade that edits them keeps working, and nothing injected runs),
  and 'wasm-unsafe-eval' (the wasm is compiled with ``WebAssembly.instantiate``);
- connections to 'self' and to the gRPC server the recording comes from;
- styles from 'self' and inline: the page's <style> block and the ``style`` attributes of its
  loading and error screens (an inline style can fetch nothing outside: fonts and images are
  'self' only);
- everything else 'self' only (``default-src``): the viewer creates no worker and no
  websocket, and loads no font or image by URL (it draws its own in WebGL).

No policy covers ``<link rel=preconnect>`` or ``dns-prefetch``: Chromium resolves and
connects to their host as soon as it parses them. The proxy drops them from the page, and
``Link`` headers, and sends ``X-DNS-Prefetch-Control: off`` against the prefetching of the
page's own links.

Bodies are streamed in 64 KiB pieces (the wasm is 43 MB): with Content-Length when Rerun
sends one, else chunked (Rerun's server sends large files chunked); only an HTML page is read
whole, to edit it and hash its scripts. The proxy asks for no compression (``Accept-Encoding:
identity``), so the page is plain text and every length is the length of the bytes sent.
"""

from __future__ import annotations

import base64
import hashlib
import http.client
import http.server
import re
import socket
import threading

from hil.errors import RecordingError

CHUNK_BYTES = 1 << 16
UPSTREAM_TIMEOUT_S = 30.0
POLL_S = 0.1  # how soon close() stops the accepting thread
IDLE_TIMEOUT_S = 120.0  # a keep-alive connection left idle this long is closed
# RFC 9110 section 7.6.1, and the ones a proxy must not pass on
HOP_BY_HOP = frozenset({"connection", "keep-alive", "proxy-connection", "proxy-authenticate",
                        "proxy-authorization", "te", "trailer", "transfer-encoding",
                        "upgrade"})
# set here, or dropped: a Link header can preconnect as the <link> tags can
REPLACED = frozenset({"content-length", "content-security-policy",
                      "content-security-policy-report-only", "x-dns-prefetch-control", "link"})
_INLINE_SCRIPT = re.compile(rb"<script\b([^>]*)>(.*?)</script\s*>", re.IGNORECASE | re.DOTALL)
_SRC_ATTRIBUTE = re.compile(rb"\ssrc\s*=", re.IGNORECASE)
_LINK = re.compile(rb"<link\b[^>]*>", re.IGNORECASE)
_REL = re.compile(rb"""\srel\s*=\s*(?:"([^"]*)"|'([^']*)'|([^\s"'>]+))""", re.IGNORECASE)
_HINTS = frozenset({b"preconnect", b"dns-prefetch"})


def content_security_policy(grpc_port: int, inline_scripts: tuple[bytes, ...] = ()) -> str:
    """The policy of the viewer page: 'self' (the proxy on 127.0.0.1), the gRPC server on
    127.0.0.1:``grpc_port``, and the page's own ``inline_scripts`` (their text, as in the
    page) by hash."""
    hashes = "".join(f" '{script_hash(s)}'" for s in inline_scripts)
    return "; ".join([
        "default-src 'self'",
        f"script-src 'self' 'wasm-unsafe-eval'{hashes}",
        f"connect-src 'self' http://127.0.0.1:{grpc_port}",
        "style-src 'self' 'unsafe-inline'",
    ])


def script_hash(script: bytes) -> str:
    """The CSP source of one inline script: 'sha256-' and the base64 of the SHA-256 of its
    text. An HTML parser turns CR LF and CR into LF before the browser hashes the text."""
    text = script.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    return "sha256-" + base64.b64encode(hashlib.sha256(text).digest()).decode("ascii")


def without_connection_hints(html: bytes) -> bytes:
    """The page without its <link rel=preconnect> and <link rel=dns-prefetch> tags."""
    def keep(link: re.Match) -> bytes:
        rel = _REL.search(link.group(0))
        words = b" ".join(g for g in rel.groups() if g).lower().split() if rel else []
        return b"" if _HINTS.intersection(words) else link.group(0)

    return _LINK.sub(keep, html)


def inline_scripts(html: bytes) -> tuple[bytes, ...]:
    """The text of every <script> without ``src`` in an HTML page (UTF-8, as Rerun's is)."""
    return tuple(body for attrs, body in _INLINE_SCRIPT.findall(html)
                 if not _SRC_ATTRIBUTE.search(attrs))


class WebProxy:
    """The proxy on 127.0.0.1:``port`` (0: a free one; ``.port`` says which) in front of the
    web server on 127.0.0.1:``upstream_port``; ``grpc_port`` goes into the policy.

    Binds at once (a port in use is a ``RecordingError`` before anything else starts);
    ``start()`` serves from a thread of its own, one more thread per connection. ``close()``
    stops serving, closes every open connection and waits for their threads."""

    def __init__(self, port: int, upstream_port: int, grpc_port: int):
        try:
            self._server = _Server(("127.0.0.1", port), _Handler)
        except OSError as exc:
            raise RecordingError(f"cannot serve the web viewer on 127.0.0.1:{port}: "
                                 f"{exc.strerror or exc}") from exc
        self._server.upstream_port = upstream_port
        self._server.grpc_port = grpc_port
        self._thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        return self._server.server_address[1]

    @property
    def upstream_port(self) -> int:
        return self._server.upstream_port

    def start(self) -> WebProxy:
        self._thread = threading.Thread(target=self._server.serve_forever,
                                        args=(POLL_S,), name="crane-hil-webproxy", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        if self._thread is not None:
            self._server.shutdown()
            self._thread.join()
            self._thread = None
        self._server.close_connections()
        self._server.server_close()  # and joins the connections' threads

    def __enter__(self) -> WebProxy:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Server(http.server.ThreadingHTTPServer):
    """Remembers its open connections, so that closing the proxy can close them: a browser
    keeps its connections open, and their threads wait in ``recv``. The threads are not
    daemons, so that ``server_close`` joins them."""

    daemon_threads = False
    upstream_port: int
    grpc_port: int

    def __init__(self, address, handler):
        self._open: set[socket.socket] = set()
        self._open_lock = threading.Lock()
        super().__init__(address, handler)

    def opened(self, sock: socket.socket) -> None:
        with self._open_lock:
            self._open.add(sock)

    def closed(self, sock: socket.socket) -> None:
        with self._open_lock:
            self._open.discard(sock)

    def close_connections(self) -> None:
        with self._open_lock:
            for sock in self._open:
                try:
                    sock.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass


class _Handler(http.server.BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"  # keep-alive; chunked bodies to HTTP/1.1 clients
    timeout = IDLE_TIMEOUT_S
    disable_nagle_algorithm = True  # headers and body are two writes: no 40 ms delayed ACK
    server: _Server

    def setup(self) -> None:
        super().setup()
        self.server.opened(self.connection)

    def finish(self) -> None:
        self.server.closed(self.connection)
        try:
            super().finish()
        except OSError:
            pass

    def do_GET(self) -> None:
        self._forward(send_body=True)

    def do_HEAD(self) -> None:
        self._forward(send_body=False)

    def log_message(self, format: str, *args) -> None:
        pass  # `crane-hil view` prints the address and nothing per request

    def _forward(self, send_body: bool) -> None:
        """Asks Rerun's server with GET (also for HEAD: an HTML page's policy needs its body;
        other bodies are not read), answers with its status and headers, the policy, and the
        body unless HEAD. Only a path: an absolute URL would make this a proxy to anywhere."""
        if not self.path.startswith("/"):
            self.send_error(400, "only a path on this server")
            return
        upstream = http.client.HTTPConnection("127.0.0.1", self.server.upstream_port,
                                              timeout=UPSTREAM_TIMEOUT_S)
        try:
            try:
                upstream.request("GET", self.path, headers=self._upstream_headers())
                resp = upstream.getresponse()
            except (OSError, http.client.HTTPException) as exc:
                self.send_error(502, f"Rerun's web server on 127.0.0.1:"
                                     f"{self.server.upstream_port} does not answer: {exc}")
                return
            try:
                self._answer(resp, send_body)
            except (OSError, http.client.HTTPException):
                self.close_connection = True  # the browser left, or Rerun's server did
        finally:
            upstream.close()

    def _upstream_headers(self) -> dict[str, str]:
        named = {v.strip().lower() for v in self.headers.get("Connection", "").split(",")}
        return {k: v for k, v in self.headers.items()
                if k.lower() not in HOP_BY_HOP | named | {"host", "accept-encoding"}}

    def _answer(self, resp: http.client.HTTPResponse, send_body: bool) -> None:
        headers = [(k, v) for k, v in resp.getheaders()
                   if k.lower() not in HOP_BY_HOP | REPLACED]
        no_body = resp.status in (204, 304) or 100 <= resp.status < 200
        html = resp.getheader("Content-Type", "").lower().startswith("text/html")
        page = without_connection_hints(resp.read()) if html else b""
        policy = content_security_policy(self.server.grpc_port, inline_scripts(page))
        self.send_response_only(resp.status, resp.reason)  # Rerun's Server and Date headers
        for k, v in headers:
            self.send_header(k, v)
        self.send_header("Content-Security-Policy", policy)
        self.send_header("X-DNS-Prefetch-Control", "off")  # of the page's links
        chunked = False
        if html:
            self.send_header("Content-Length", str(len(page)))
        elif resp.length is not None:
            self.send_header("Content-Length", str(resp.length))
        elif no_body:
            pass
        elif self.request_version == "HTTP/1.1":
            chunked = True
            self.send_header("Transfer-Encoding", "chunked")
        else:  # an HTTP/1.0 client: the end of the body is the end of the connection
            self.close_connection = True
        if self.close_connection:
            self.send_header("Connection", "close")
        self.end_headers()
        if not send_body or no_body:
            return
        if html:
            self.wfile.write(page)
            return
        while piece := resp.read(CHUNK_BYTES):
            self.wfile.write(b"%x\r\n%s\r\n" % (len(piece), piece) if chunked else piece)
        if chunked:
            self.wfile.write(b"0\r\n\r\n")
