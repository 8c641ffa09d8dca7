"""A scripted HTTP server on 127.0.0.1 that speaks the VLM providers' wire formats (for tests)."""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


def openai_reply(text):
    return {"id": "chatcmpl-1", "object": "chat.completion", "model": "gpt-4o",
            "choices": [{"index": 0, "message": {"role": "assistant", "content": text}, "finish_reason": "stop"}]}


def anthropic_reply(text):
    return {"id": "msg_1", "type": "message", "role": "assistant", "model": "claude",
            "content": [{"type": "text", "text": text}], "stop_reason": "end_turn"}


def gemini_reply(text):
    return {"candidates": [{"content": {"role": "model", "parts": [{"text": text}]}, "finishReason": "STOP"}]}


def ollama_reply(text):
    return {"model": "llava", "message": {"role": "assistant", "content": text}, "done": True}


ERRORS = {  # each API's error body
    "openai": lambda code, msg: {"error": {"message": msg, "type": "server_error", "code": code}},
    "anthropic": lambda code, msg: {"type": "error", "error": {"type": "api_error", "message": msg}},
    "gemini": lambda code, msg: {"error": {"code": code, "message": msg, "status": "UNAVAILABLE"}},
    "ollama": lambda code, msg: {"error": msg},
}
REPLIES = {"openai": openai_reply, "anthropic": anthropic_reply, "gemini": gemini_reply, "ollama": ollama_reply}


class ScriptedServer:
    """Answers requests from a script of steps, then repeats the last one. Steps:
    ("answer", text) | ("status", code, message) | ("raw", body text) | ("sleep", seconds, text) |
    ("json", object) | ("block", threading.Event, text): answer once the event is set."""

    def __init__(self, api: str, script):
        self.api, self.script, self.requests, self.lock = api, list(script), [], threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_POST(self):
                length = int(self.headers.get("content-length", 0))
                body = self.rfile.read(length)
                with server.lock:
                    server.requests.append({"path": self.path, "headers": dict(self.headers), "json": json.loads(body)})
                    step = server.script.pop(0) if len(server.script) > 1 else server.script[0]
                kind = step[0]
                if kind == "sleep":
                    time.sleep(step[1])
                    return self._send(200, json.dumps(REPLIES[server.api](step[2])))
                if kind == "block":
                    step[1].wait()
                    return self._send(200, json.dumps(REPLIES[server.api](step[2])))
                if kind == "answer":
                    return self._send(200, json.dumps(REPLIES[server.api](step[1])))
                if kind == "json":
                    return self._send(200, json.dumps(step[1]))
                if kind == "raw":
                    return self._send(200, step[1])
                if kind == "status":
                    return self._send(step[1], json.dumps(ERRORS[server.api](step[1], step[2])))
                raise AssertionError(f"unknown step {step}")

            def _send(self, code, text):
                data = text.encode()
                try:
                    self.send_response(code)
                    self.send_header("content-type", "application/json")
                    self.send_header("content-length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):   # the client gave up (timeout test)
                    pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()
