"""The whole hardware path on one machine: the stand-kick regimen trains through the emulated
cell (PyBullet stand scene behind a real socket, noisy tracker), by library and by CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet")

from kickctl.backends.hardware import HardwareBackend  # noqa: E402
from kickctl.backends.hardware.emulator import NOISY_TRACKER, EmulatedCell, Faults, PyBulletWorld  # noqa: E402
from kickctl.tasks import STAND  # noqa: E402
from tests.support.paths import ROOT  # noqa: E402
from tests.support.processes import start_bridge  # noqa: E402

REGIMEN = ROOT / "regimens" / "stand-kick.yaml"

pytestmark = [pytest.mark.slow, pytest.mark.cost(14)]


def _demo_overrides():
    """The shipped regimen asks the backend for demonstrations; if the scene has none yet,
    seed with perturbations of the nominal kick instead."""
    from kickctl.backends.pybullet import PyBulletBackend

    with PyBulletBackend(STAND) as pb:
        has = bool(pb.demonstrations())
    return [] if has else ["demonstrations={perturb: 5, scale: 0.04}"]


def _journal(path):
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def test_stand_regimen_trains_through_the_emulated_cell(tmp_path):
    from kickctl.regimen import load_regimen
    from kickctl.training.episode import train_episode

    reg = load_regimen(REGIMEN, ["budget=60", *_demo_overrides()])
    journal = tmp_path / "cell.jsonl"
    records = []
    # two connection drops mid-run, after the 2nd and the 4th trial (an episode has >= 8:
    # demonstrations plus the 5 first-attempt successes that prowess 5 asks for)
    with EmulatedCell(PyBulletWorld, tracker=NOISY_TRACKER, record=journal, seed=1,
                      faults=Faults.parse(["drop-after=2,4"])) as cell:
        with HardwareBackend(STAND, bridge=cell.address, timeout=5.0, give_up_after=10.0) as be:
            res = train_episode(reg, be, np.random.SeedSequence(0), on_trial=records.append)
    assert res.status in ("completed", "not_converged")
    assert res.trials_total == len(records) > 5
    sent = [r for r in records if r.reason != "refused"]
    ids = [r.outcome["info"]["trial_id"] for r in sent]
    results = {r["trial_id"]: r for r in _journal(journal) if r["event"] == "result"}
    # every trial sent was executed exactly once, and nothing else was
    assert len(set(ids)) == len(ids) and set(ids) == set(results)
    replayed = [r["trial_id"] for r in _journal(journal) if r.get("action") == "replayed"]
    assert len(replayed) == 2 and set(replayed) <= set(ids)
    # what the tracker fit measured agrees with the scene's true crossing
    errs = []
    for r in sent:
        truth = results[r.outcome["info"]["trial_id"]]["truth"]
        if r.feasible and truth["feasible"]:
            errs.append(np.hypot(*(r.xf[3:] - np.array(truth["crossing"]))))
    assert len(errs) >= 0.8 * len(sent)
    assert max(errs) < 0.02 and np.median(errs) < 0.005


def test_cli_trains_and_dry_runs_against_a_bridge_process(tmp_path):
    proc, address = start_bridge(tmp_path, "--fault", "slow-reset=0.1", "--fault", "drop-after=3")
    try:
        sets = ["--set", "budget=12"]
        for o in _demo_overrides():
            sets += ["--set", o]
        base = [sys.executable, "-m", "kickctl.cli", "train", str(REGIMEN), "--backend", "hardware",
                "--bridge", address, *sets]
        dry = subprocess.run(base + ["--dry-run"], capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert dry.returncode == 0, dry.stderr
        journal = tmp_path / "cell.jsonl"
        assert not journal.exists() or not [r for r in _journal(journal) if r.get("type") == "execute"]
        run = subprocess.run(base + ["--out", str(tmp_path / "runs"), "--no-figures", "--json"],
                             capture_output=True, text=True, cwd=ROOT, timeout=300)
        assert run.returncode == 0, run.stderr
        # the status lines a user sees on stderr: the ball reset, the lost connection, the resume
        assert "waiting for the ball to be put back" in run.stderr
        assert "run paused" in run.stderr and "is back" in run.stderr
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    trials = [json.loads(line) for f in (tmp_path / "runs").rglob("trials.jsonl")
              for line in f.read_text().splitlines() if line.strip()]
    assert len(trials) == 12
    executed = [r for r in _journal(tmp_path / "cell.jsonl") if r["event"] == "result"]
    sent = [t for t in trials if t["reason"] != "refused"]
    assert len(executed) == len(sent)
    assert {r["trial_id"] for r in executed} == {t["outcome"]["info"]["trial_id"] for t in sent}


def test_bridge_process_crash_and_restart_mid_run(tmp_path):
    """A real bridge process dies after the 3rd trial without replying (crash-after=3) and is
    restarted on the same port with the same journal while the run is paused: no trial lost,
    none executed twice."""
    import socket
    import threading

    from kickctl.regimen import load_regimen
    from kickctl.training.episode import train_episode

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc, address = start_bridge(tmp_path, "--port", str(port), "--fault", "crash-after=3")
    procs = [proc]

    def restart():
        procs[0].wait(timeout=120)
        (tmp_path / "bridge.err").rename(tmp_path / "bridge1.err")
        procs.append(start_bridge(tmp_path, "--port", str(port))[0])

    th = threading.Thread(target=restart)
    th.start()
    records = []
    try:
        reg = load_regimen(REGIMEN, ["budget=12", *_demo_overrides()])
        with HardwareBackend(STAND, bridge=address, timeout=5.0, give_up_after=60.0) as be:
            res = train_episode(reg, be, np.random.SeedSequence(3), on_trial=records.append)
    finally:
        th.join(timeout=120)
        for p in procs:
            if p.poll() is None:
                p.terminate()
                p.wait(timeout=20)
    assert procs[0].returncode == 1 and len(procs) == 2         # a crashed cell is a failure
    journal = _journal(tmp_path / "cell.jsonl")
    results = [r["trial_id"] for r in journal if r["event"] == "result"]
    sent = [r.outcome["info"]["trial_id"] for r in records if r.reason != "refused"]
    assert res.trials_total == len(records) >= 4
    assert results == sent                                  # each executed once, in order
    replayed = [r["trial_id"] for r in journal if r.get("action") == "replayed"]
    assert replayed == [sent[2]]                            # the restarted bridge answered the retry
    assert records[2].outcome["info"]["duplicate"]
