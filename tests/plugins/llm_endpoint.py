"""A pytest plugin: a real OpenAI-compatible chat endpoint on 127.0.0.1 with scripted replies, as the
``chat_server`` fixture (a stand-in for a remote LLM)."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest


class ChatServer:
    """Serves ``POST /v1/chat/completions``; ``reply`` is the content to send, ``delay_s`` a wait.

    ``raw_body`` replaces the whole HTTP body (for malformed JSON). Requests are kept.
    """

    def __init__(self) -> None:
        self.reply = "[0, 0, 0, 0, 0, 0, 0, -1]"
        self.raw_body: bytes | None = None
        self.delay_s = 0.0
        self.requests: list[dict] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                length = int(self.headers.get("Content-Length", 0))
                body = json.loads(self.rfile.read(length) or b"{}")
                server.requests.append({"path": self.path, "body": body, "auth": self.headers.get("Authorization")})
                time.sleep(server.delay_s)
                payload = (
                    server.raw_body
                    or json.dumps(
                        {
                            "id": "chatcmpl-test",
                            "object": "chat.completion",
                            "created": 0,
                            "model": body.get("model", "test"),
                            "choices": [
                                {
                                    "index": 0,
                                    "finish_reason": "stop",
                                    "message": {"role": "assistant", "content": server.reply},
                                }
                            ],
                        }
                    ).encode()
                )
                try:
                    self.send_response(200)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(payload)))
                    self.end_headers()
                    self.wfile.write(payload)
                except (BrokenPipeError, ConnectionResetError):
                    pass

            def log_message(self, *args: object) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.base_url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"


@pytest.fixture
def chat_server() -> Iterator[ChatServer]:
    """A running endpoint: set ``reply`` (or ``raw_body``, ``delay_s``), read ``requests``."""
    server = ChatServer()
    thread = threading.Thread(target=server.httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield server
    finally:
        server.httpd.shutdown()
        server.httpd.server_close()
