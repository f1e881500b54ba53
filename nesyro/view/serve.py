"""``nesyro view --serve``: the page on 127.0.0.1, with one standalone page per episode."""

from __future__ import annotations

import os
import re
import sys
import webbrowser
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from nesyro.view.page import ViewError, episode_page, is_sqlite, sweep_page, trace_page

_EPISODE = re.compile(r"^/episode/(\d+)(?:\.html)?$")


def make_server(source: str | Path, port: int = 0, plots: bool = True) -> ThreadingHTTPServer:
    """A server for ``source`` (a results database or a trace) bound to 127.0.0.1; the page
    is rendered once, here, so broken input fails before anything listens."""
    src = Path(source)
    if not src.exists():
        raise ViewError(f"{src}: no such file")
    sweep = is_sqlite(src)
    index = (sweep_page(src, plots=plots, serve=True) if sweep else trace_page(src)).encode()

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            path = self.path.split("?", 1)[0].split("#", 1)[0]
            if path in ("/", "/index.html"):
                return self._send(index)
            m = _EPISODE.match(path)
            if m and sweep:
                try:
                    return self._send(episode_page(src, int(m.group(1))).encode())
                except ViewError as e:
                    return self._send(str(e).encode(), HTTPStatus.NOT_FOUND, "text/plain")
            if path == "/favicon.ico":
                return self._send(b"", HTTPStatus.NO_CONTENT, "text/plain")
            return self._send(b"not found", HTTPStatus.NOT_FOUND, "text/plain")

        def _send(
            self, body: bytes, status: HTTPStatus = HTTPStatus.OK, kind: str = "text/html"
        ) -> None:
            self.send_response(status)
            self.send_header("Content-Type", f"{kind}; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, format: str, *args: Any) -> None:  # quiet
            pass

    return ThreadingHTTPServer(("127.0.0.1", port), Handler)


def has_display() -> bool:
    """Whether a browser window could be shown here (a desktop session, macOS or Windows)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_in_browser(target: str | Path) -> bool:
    """Open a page (a path or a URL) in the user's browser when there is a display."""
    if not has_display():
        return False
    url = target if isinstance(target, str) and "://" in target else Path(target).resolve().as_uri()
    try:
        return webbrowser.open(url)
    except webbrowser.Error:
        return False
