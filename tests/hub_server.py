"""A local HTTP server that answers like the Hugging Face Hub's file endpoint, for real
`hf_hub_download` calls in tests (no network here).

It serves files at /<repo>/resolve/<revision>/<filename> with the headers hf_hub_download reads:
X-Repo-Commit, ETag (the content's SHA-256, as the Hub gives for LFS files; `etag=` overrides
it), Content-Length, and byte ranges for resumed downloads. `requests` lists what was asked.
"""

from __future__ import annotations

import hashlib
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


class HubServer:
    def __init__(self):
        self.files: dict[str, tuple[bytes, str]] = {}
        self.requests: list[tuple[str, str]] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def do_HEAD(self):
                server._answer(self, body=False)

            def do_GET(self):
                server._answer(self, body=True)

            def log_message(self, *args):
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    @property
    def endpoint(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}"

    def put(self, repo: str, filename: str, content: bytes, etag: str | None = None, revision: str = "main") -> None:
        self.files[f"/{repo}/resolve/{revision}/{filename}"] = (content, etag or hashlib.sha256(content).hexdigest())

    def _answer(self, handler: BaseHTTPRequestHandler, body: bool) -> None:
        self.requests.append((handler.command, handler.path))
        if handler.path not in self.files:
            handler.send_response(404)
            handler.send_header("Content-Length", "0")
            handler.end_headers()
            return
        content, etag = self.files[handler.path]
        start = 0
        ranged = handler.headers.get("Range", "")
        if ranged.startswith("bytes=") and body:
            start = int(ranged[len("bytes=") :].split("-")[0] or 0)
        part = content[start:]
        handler.send_response(206 if start else 200)
        handler.send_header("X-Repo-Commit", hashlib.sha1(content).hexdigest())
        handler.send_header("ETag", f'"{etag}"')
        handler.send_header("Accept-Ranges", "bytes")
        handler.send_header("Content-Length", str(len(part)))
        if start:
            handler.send_header("Content-Range", f"bytes {start}-{len(content) - 1}/{len(content)}")
        handler.end_headers()
        if body:
            handler.wfile.write(part)

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
