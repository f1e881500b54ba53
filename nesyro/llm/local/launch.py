"""Start the local server (:mod:`nesyro.llm.local.server`) in a child process on a free
loopback port, wait until it listens, and stop it by its PID."""

from __future__ import annotations

import select
import subprocess
import sys
import tempfile
import time
from typing import Any

from nesyro.llm.local.server import READY_PREFIX

__all__ = ["LocalServer"]


class LocalServer:
    """Run :func:`nesyro.llm.local.server.main` in a child process on a free loopback port;
    stop it by PID.

    ``with LocalServer() as srv: OpenAIWriter(srv.model_name, base_url=srv.base_url)``.
    """

    def __init__(
        self,
        model_path: str | None = None,
        *,
        model_name: str = "gemma-3-270m",
        n_ctx: int = 4096,
        threads: int | None = None,
        api_key: str | None = None,
        max_tokens_cap: int = 1024,
        startup_timeout_s: float = 120.0,
    ) -> None:
        self.model_path = model_path
        self.model_name = model_name
        self.n_ctx = n_ctx
        self.threads = threads
        self.api_key = api_key
        self.max_tokens_cap = max_tokens_cap
        self.startup_timeout_s = startup_timeout_s
        self.proc: subprocess.Popen[str] | None = None
        self.base_url = ""
        self._stderr: Any = None

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    def start(self) -> LocalServer:
        cmd = [
            sys.executable,
            "-m",
            "nesyro.llm.local",
            "--port",
            "0",
            "--model-name",
            self.model_name,
            "--n-ctx",
            str(self.n_ctx),
            "--max-tokens-cap",
            str(self.max_tokens_cap),
        ]
        if self.model_path:
            cmd += ["--model", str(self.model_path)]
        if self.threads:
            cmd += ["--threads", str(self.threads)]
        if self.api_key:
            cmd += ["--api-key", self.api_key]
        # kept open while the child runs: its stderr, for the error message if it dies
        self._stderr = tempfile.TemporaryFile(mode="w+", encoding="utf-8")  # noqa: SIM115
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=self._stderr, text=True, bufsize=1
        )
        deadline = time.monotonic() + self.startup_timeout_s
        assert self.proc.stdout is not None
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                self.stop()
                raise RuntimeError(f"local server did not start in {self.startup_timeout_s:g} s")
            ready, _, _ = select.select([self.proc.stdout], [], [], min(left, 0.5))
            if ready:
                line = self.proc.stdout.readline()
                if line.startswith(READY_PREFIX):
                    self.base_url = line[len(READY_PREFIX) :].split()[0]
                    return self
                if line:
                    continue
            code = self.proc.poll()
            if code is not None:
                err = self.stderr_tail()
                self.stop()
                raise RuntimeError(f"local server exited with code {code}: {err or '(no output)'}")

    def stderr_tail(self, n: int = 400) -> str:
        if self._stderr is None:
            return ""
        self._stderr.flush()
        self._stderr.seek(0)
        text = self._stderr.read()
        return " ".join(text.split())[-n:]

    def stop(self) -> None:
        """Terminate the child by its PID (SIGTERM, then SIGKILL after 10 s)."""
        proc, self.proc = self.proc, None
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        if proc is not None and proc.stdout is not None:
            proc.stdout.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None
        self.proc = proc if proc is not None and proc.returncode is None else None

    def __enter__(self) -> LocalServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
