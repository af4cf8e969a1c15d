"""Safety and control of a robot cell (issue 24, section 1): one SIGTERM or SIGINT stops a hardware
run in every state, waiting and retrying included, and writes ``interrupted``; a missing or wrong
token fails within seconds with one line and exit 2; replay on a hardware run needs ``--on-cell``;
the bridge exits 130 on SIGTERM. Connections only to loopback."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from kickctl import stopping
from kickctl.backends.hardware import HardwareBackend
from kickctl.backends.hardware.emulator import QUIET_TRACKER, EmulatedCell, Faults
from kickctl.tasks import STAND
from kickctl.training import StopFlag
from tests.support.paths import ROOT
from tests.support.processes import start_bridge
from tests.support.toy_cell import ToyGenerator, ToyWorld

REGIMEN = ROOT / "regimens" / "stand-kick.yaml"
TOKEN = "correct-horse-battery-staple"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop_soon(delay: float):
    threading.Timer(delay, stopping.request).start()


@pytest.fixture(autouse=True)
def _no_stop_left():
    stopping.clear()
    yield
    stopping.clear()


# -- the client: every wait looks at the stop request ------------------------------------------

def test_a_stop_ends_the_reconnection_loop_to_a_dead_bridge():
    be = HardwareBackend(STAND, bridge=f"tcp://127.0.0.1:{_free_port()}", generator=ToyGenerator(), timeout=0.5)
    _stop_soon(0.5)
    t0 = time.monotonic()
    with pytest.raises(stopping.StopRequested):
        be.trial((), (0.0, 0.0))            # give_up_after None: without a stop it would retry for ever
    assert time.monotonic() - t0 < 3


def test_a_stop_ends_the_wait_for_the_ball_and_sends_no_new_kick():
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, faults=Faults.parse(["slow-reset=60"])).start()
    try:
        with HardwareBackend(STAND, bridge=c.address, generator=ToyGenerator(), timeout=2.0) as be:
            assert be.trial((), (0.0, 0.0)).feasible
            _stop_soon(0.5)
            t0 = time.monotonic()
            with pytest.raises(stopping.StopRequested):
                be.trial((), (0.1, 0.0))    # the ball takes 60 s to come back
            assert time.monotonic() - t0 < 3
        assert len(c.world.executed) == 1
    finally:
        c.stop()


def test_a_stop_ends_the_wait_for_a_reply_that_never_comes():
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, faults=Faults.parse(["delay=30"])).start()
    try:
        be = HardwareBackend(STAND, bridge=c.address, generator=ToyGenerator(), timeout=60.0)
        _stop_soon(0.5)
        t0 = time.monotonic()
        with pytest.raises(stopping.StopRequested):
            be.trial((), (0.0, 0.0))        # hello is answered only after 30 s
        assert time.monotonic() - t0 < 3
        be.client.close()
        be.generator.close()
    finally:
        c.stop()




def test_stop_flag_sets_and_clears_the_process_wide_request():
    with StopFlag() as flag:
        assert not stopping.requested()
        flag.set()
        assert stopping.requested() and flag()
    assert not stopping.requested()


# -- the command line ---------------------------------------------------------------------------

def _kickctl(*args, **kw):
    """Start kickctl; its stderr goes to a file (read by _wait_for and _finish)."""
    import tempfile

    env = dict(os.environ, PYTHONUNBUFFERED="1", NO_COLOR="1")
    env.pop("KICKCTL_BRIDGE_TOKEN", None)
    env.update(kw.pop("env", {}))
    err = tempfile.NamedTemporaryFile("w+", suffix=".err", delete=False)
    proc = subprocess.Popen([sys.executable, "-m", "kickctl.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=err, text=True)
    proc.errfile = Path(err.name)
    return proc


def _wait_for(proc, pattern: str, timeout: float) -> str:
    """Wait until ``pattern`` appears on the process's stderr; return what it said so far."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        text = proc.errfile.read_text()
        if re.search(pattern, text):
            return text
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    raise AssertionError(f"{pattern!r} not seen within {timeout} s: {proc.errfile.read_text()}")


def _finish(proc, timeout: float):
    out, _ = proc.communicate(timeout=timeout)
    err = proc.errfile.read_text()
    proc.errfile.unlink()
    return proc.returncode, out, err


@pytest.fixture
def token_cell(tmp_path):
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER, token=TOKEN).start()
    yield c
    c.stop()


@pytest.mark.parametrize("how", ["none", "wrong"])
def test_a_missing_or_wrong_token_fails_within_seconds_with_one_line(tmp_path, token_cell, how):
    extra, env = [], {}
    if how == "wrong":
        env["KICKCTL_BRIDGE_TOKEN"] = "not-the-right-token-at-all"
    t0 = time.monotonic()
    p = _kickctl("train", str(REGIMEN), "--backend", "hardware", "--bridge", token_cell.address,
                 "--out", str(tmp_path / "runs"), *extra, env=env)
    code, out, err = _finish(p, timeout=30)
    assert time.monotonic() - t0 < 15
    assert code == 2, err
    lines = [line for line in err.splitlines() if line.strip() and "pybullet build time" not in line]
    assert len(lines) == 1 and "Traceback" not in err, err
    if how == "none":
        assert "requires a token and none was given" in lines[0]
        assert "backend_options.token_file=FILE" in lines[0] and "KICKCTL_BRIDGE_TOKEN" in lines[0]
    else:
        assert "refused the token" in lines[0]
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())   # no run made


def test_the_right_token_from_a_file_is_accepted(tmp_path, token_cell):
    tok = tmp_path / "token"
    tok.write_text(TOKEN + "\n")
    tok.chmod(0o600)
    p = _kickctl("train", str(REGIMEN), "--backend", "hardware", "--bridge", token_cell.address, "--dry-run",
                 "--set", f"backend_options.token_file={tok}")
    code, out, err = _finish(p, timeout=60)
    assert "token" not in err and "nothing was moved" in out, err


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_one_signal_stops_a_run_that_waits_for_a_dead_bridge(tmp_path, sig):
    p = _kickctl("train", str(REGIMEN), "--backend", "hardware", "--bridge", f"tcp://127.0.0.1:{_free_port()}",
                 "--out", str(tmp_path / "runs"), "--name", "r", "--no-figures")
    _wait_for(p, r"unreachable.*retrying", timeout=60)
    time.sleep(0.3)
    t0 = time.monotonic()
    p.send_signal(sig)
    code, out, err = _finish(p, timeout=15)
    assert time.monotonic() - t0 < 5
    assert code == 130, err
    assert json.loads((tmp_path / "runs" / "r" / "run.json").read_text())["status"] == "interrupted"
    assert "Traceback" not in err


def test_one_sigterm_stops_a_run_that_waits_for_the_ball_and_replay_needs_on_cell(tmp_path):
    pytest.importorskip("pybullet")  # a real bridge process, PyBullet stand scene
    bridge, address = start_bridge(tmp_path, "--fault", "slow-reset=120", "--no-tracker-noise")
    try:
        p = _kickctl("train", str(REGIMEN), "--backend", "hardware", "--bridge", address,
                     "--out", str(tmp_path / "runs"), "--name", "r", "--no-figures")
        _wait_for(p, r"waiting for the ball to be put back", timeout=120)
        t0 = time.monotonic()
        p.send_signal(signal.SIGTERM)
        code, out, err = _finish(p, timeout=15)
        assert time.monotonic() - t0 < 5
        assert code == 130, err
        run = tmp_path / "runs" / "r"
        assert json.loads((run / "run.json").read_text())["status"] == "interrupted"
        summary = json.loads((run / "episodes" / "000" / "summary.json").read_text())
        trials = (run / "episodes" / "000" / "trials.jsonl").read_text().splitlines()
        assert summary["status"] == "interrupted" and summary["trials_total"] == len(trials) == 1
        assert summary["demonstrations"] == 1            # the log starts with a demonstration: counted
        # replay on a hardware run would move the robot: refused without --on-cell, nothing sent
        executed = _executions(tmp_path)
        r = subprocess.run([sys.executable, "-m", "kickctl.cli", "replay", str(run), "--trial", "0"],
                           capture_output=True, text=True, cwd=ROOT, timeout=60)
        assert r.returncode == 2 and "--on-cell" in r.stderr and "robot moves" in r.stderr
        assert "Traceback" not in r.stderr and _executions(tmp_path) == executed
    finally:
        bridge.send_signal(signal.SIGTERM)
        assert bridge.wait(timeout=20) == 130            # the bridge too: SIGTERM is an interrupt


def _executions(tmp_path) -> int:
    journal = tmp_path / "cell.jsonl"
    return sum(1 for line in journal.read_text().splitlines() if '"event":"result"' in line)


def test_replay_on_cell_kicks_again_and_exits_0(tmp_path):
    pytest.importorskip("pybullet")
    bridge, address = start_bridge(tmp_path)
    try:
        run_dir = tmp_path / "runs" / "r"
        t = subprocess.run([sys.executable, "-m", "kickctl.cli", "train", str(REGIMEN), "--backend", "hardware",
                            "--bridge", address, "--out", str(tmp_path / "runs"), "--name", "r", "--no-figures",
                            "--set", "budget=2"], capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert t.returncode in (0, 1), t.stderr
        before = _executions(tmp_path)
        r = subprocess.run([sys.executable, "-m", "kickctl.cli", "replay", str(run_dir), "--trial", "1",
                            "--on-cell", "--json"], capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert r.returncode == 0, r.stderr
        assert "trial 1" not in r.stderr
        assert _executions(tmp_path) == before + 1        # it really kicked on the cell
        assert json.loads(r.stdout)["trial"] == 1
    finally:
        bridge.send_signal(signal.SIGTERM)
        bridge.wait(timeout=20)


def test_on_cell_is_refused_for_a_simulator_run(tmp_path):
    t = subprocess.run([sys.executable, "-m", "kickctl.cli", "train", str(REGIMEN), "--backend", "analytic",
                        "--out", str(tmp_path), "--name", "a", "--no-figures", "--set", "budget=6"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert t.returncode in (0, 1), t.stderr
    r = subprocess.run([sys.executable, "-m", "kickctl.cli", "replay", str(tmp_path / "a"), "--trial", "0",
                        "--on-cell"], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 2 and "--on-cell is for hardware runs" in r.stderr


def test_bridge_help_names_its_default():
    r = subprocess.run([sys.executable, "-m", "kickctl.cli", "train", "--help"], capture_output=True, text=True,
                       cwd=ROOT, timeout=60, env=dict(os.environ, COLUMNS="200", NO_COLOR="1"))
    assert "tcp://127.0.0.1:47300" in r.stdout


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(25)
