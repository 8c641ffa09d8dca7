"""A real HTTP server on 127.0.0.1 that answers from a script, for testing HTTP clients offline."""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Callable


@dataclass
class Reply:
    status: int = 200
    body: object = None          # dict/list -> JSON; str/bytes -> sent as is; callable(request) -> either
    headers: dict = field(default_factory=dict)
    delay: float = 0.0           # seconds to wait before answering (to provoke client timeouts)
    cut_after: int | None = None  # send only this many bytes of the body, then close (a cut-off download)


class ScriptedServer:
    """Serves `replies` in order (the last one repeats); records every request as (method, path, headers, json).

    GET and HEAD get the same replies as POST (HEAD without the body); a callable `replies(request)`
    can serve files by path.
    """

    def __init__(self, replies: list[Reply] | Callable[[dict], Reply]):
        self.replies = replies
        self.requests: list[dict] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def do_POST(self):  # noqa: N802 (http.server's naming)
                self._answer()

            def do_GET(self):  # noqa: N802
                self._answer()

            def do_HEAD(self):  # noqa: N802
                self._answer()

            def _answer(self):
                length = int(self.headers.get("content-length", 0))
                raw = self.rfile.read(length) if length else b""
                try:
                    payload = json.loads(raw) if raw else None
                except ValueError:
                    payload = None
                request = {"method": self.command, "path": self.path, "headers": dict(self.headers), "json": payload}
                reply = server._next(request)
                if reply.delay:
                    time.sleep(reply.delay)
                body = reply.body(request) if callable(reply.body) else reply.body
                data = body if isinstance(body, bytes) else (
                    body.encode() if isinstance(body, str) else json.dumps(body).encode())
                try:
                    self.send_response(reply.status)
                    headers = {"content-type": "application/json", "content-length": str(len(data)), **reply.headers}
                    for k, v in headers.items():
                        self.send_header(k, v)
                    if reply.cut_after is not None:
                        self.send_header("connection", "close")
                        self.close_connection = True
                    self.end_headers()
                    if self.command != "HEAD":
                        self.wfile.write(data if reply.cut_after is None else data[:reply.cut_after])
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (timeout test)

            def log_message(self, *args):
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self._lock = threading.Lock()

    def _next(self, request: dict) -> Reply:
        with self._lock:
            self.requests.append(request)
            if callable(self.replies):
                return self.replies(request)
            index = min(len(self.requests) - 1, len(self.replies) - 1)
            return self.replies[index]

    def __enter__(self) -> "ScriptedServer":
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()
