"""The command line as a process, for the tests that signal, kill or race it (a plain helper).

:func:`kickctl_proc` starts ``python -m kickctl.cli ...`` in the checkout, :func:`wait_for_lines`
waits for a trial log to grow while it runs, :func:`trials_bytes` reads an episode's log;
:func:`start_bridge` serves the emulated cell (``kickctl bridge --emulate``, the PyBullet stand scene)
as a process and returns its address.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

from tests.support.paths import ROOT


def kickctl_proc(*args, **kw) -> subprocess.Popen:
    """``kickctl *args`` (each turned into text) as a process in the checkout, its output piped as text."""
    return subprocess.Popen([sys.executable, "-m", "kickctl.cli", *map(str, args)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def trials_bytes(run: Path, ep: int = 0) -> bytes:
    """The trial log of episode ``ep`` of the run directory ``run``, as bytes."""
    return (Path(run) / "episodes" / f"{ep:03d}" / "trials.jsonl").read_bytes()


def wait_for_lines(path: Path, n: int, proc, timeout: float = 60.0) -> None:
    """Return once the file ``path`` holds ``n`` lines; fail if ``proc`` ends first or ``timeout`` s pass."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists() and path.read_bytes().count(b"\n") >= n:
            return
        if proc.poll() is not None:
            raise AssertionError(f"process ended before {n} trials: {proc.stderr.read()}")
        time.sleep(0.002)
    raise AssertionError("timed out")


def start_bridge(tmp_path: Path, *extra) -> tuple[subprocess.Popen, str]:
    """``kickctl bridge --emulate`` as a process (on a free port unless ``extra`` names one), recording to
    ``tmp_path/cell.jsonl`` and logging to ``tmp_path/bridge.err``: the process and the ``tcp://`` address
    it listens on, once it says so (within 60 s, else it is killed and the test fails with its log)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    err = open(tmp_path / "bridge.err", "w+")
    port = [] if "--port" in extra else ["--port", "0"]
    proc = subprocess.Popen([sys.executable, "-m", "kickctl.cli", "bridge", "--emulate", *port,
                             "--record", str(tmp_path / "cell.jsonl"), *extra],
                            stdout=subprocess.DEVNULL, stderr=err, env=env, cwd=ROOT)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        m = re.search(r"listening on (tcp://\S+)", (tmp_path / "bridge.err").read_text())
        if m:
            return proc, m.group(1)
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    proc.kill()
    raise AssertionError("bridge did not start: " + (tmp_path / "bridge.err").read_text())
