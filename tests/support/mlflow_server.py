"""An ``mlflow server`` on a SQLite store, on loopback, for tests/test_export_mlflow.py (a plain helper).

Its start (migrating a fresh store) takes 5-10 s of one core, twice that on the loaded machine.
``tests/conftest.py`` starts it once, in pytest-xdist's controller as it sets up the workers, if the paths
given include that file, so that it comes up while the workers start and run the files before it; the
file's fixture then only waits for it (or starts one itself, when it finds none).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from dataclasses import dataclass
from pathlib import Path


@dataclass
class Server:
    proc: subprocess.Popen
    uri: str
    root: Path
    log: object

    def wait(self, timeout: float = 300.0) -> str:
        """The URI once /health answers; RuntimeError with the server's log if it died or timed out."""
        return wait_for(self.uri, timeout, self)

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=3)  # a test store: nothing to shut down cleanly for
            except (ProcessLookupError, subprocess.TimeoutExpired):
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10)
        self.log.close()


def wait_for(uri: str, timeout: float = 300.0, server: Server | None = None) -> str:
    """``uri`` once its /health answers (a server started by another process: pytest-xdist's controller);
    RuntimeError if it does not within ``timeout`` s, with the log of ``server`` when given and it died."""
    deadline = time.monotonic() + timeout  # a fresh SQLite store is migrated first: slow on a loaded machine
    while True:
        try:
            with urllib.request.urlopen(f"{uri}/health", timeout=2) as r:
                if r.status == 200:
                    return uri
        except OSError:
            pass
        died = server is not None and server.proc.poll() is not None
        if died or time.monotonic() > deadline:
            log = (server.root / "server.log").read_text()[-3000:] if server is not None else "(started elsewhere)"
            raise RuntimeError(f"mlflow server at {uri} did not start: {log}")
        time.sleep(0.5)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(root: Path | None = None) -> Server:
    """Start the server (not waiting for it) in ``root`` (default: a fresh temporary folder)."""
    root = Path(root) if root is not None else Path(tempfile.mkdtemp(prefix="kickctl-mlflow-"))
    port = _free_port()
    exe = Path(sys.executable).with_name("mlflow")
    cmd = [str(exe) if exe.exists() else "mlflow", "server", "--backend-store-uri", f"sqlite:///{root / 'db.sqlite'}",
           "--artifacts-destination", str(root / "artifacts"), "--host", "127.0.0.1", "--port", str(port),
           # one worker: uvicorn then runs the app in its own process, with no supervisor to kill a worker
           # whose start is slow on a loaded machine (with two, both "died" under the full suite)
           "--workers", "1"]
    log = open(root / "server.log", "w")
    # no job execution: the export uses none, and it starts three more processes (huey consumers), each
    # importing mlflow, beside the two test workers
    env = dict(os.environ, MLFLOW_SERVER_ENABLE_JOB_EXECUTION="false")
    proc = subprocess.Popen(cmd, cwd=root, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, env=env)
    return Server(proc, f"http://127.0.0.1:{port}", root, log)
