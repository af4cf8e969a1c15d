"""What a new user hits on the command line (issue 24, section 2): a dead Ray address, unbounded
learner options, ``sweep --dry-run``, internal text reaching the user, miscounts."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.support.clirun import cli, err_lines
from tests.support.paths import ROOT

REGIMENS = ROOT / "regimens"
STAND = REGIMENS / "stand-kick.yaml"


def _dead_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- a dead Ray cluster address ----------------------------------------------------------------------

@pytest.mark.parametrize("cmd", ["sweep", "train"])
def test_a_dead_ray_address_fails_fast_naming_it_and_leaves_nothing(tmp_path, cmd):
    pytest.importorskip("ray")
    extra = ["--episodes", "1"] + (["--grid", "stages.0.tolerance=0.1,0.2"] if cmd == "sweep" else [])
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "kickctl.cli", cmd, str(STAND), "--backend", "analytic", *extra,
                        "--executor", "ray", "--address", "127.0.0.1:1", "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert time.monotonic() - t0 < 15
    assert r.returncode == 2
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "127.0.0.1:1" in lines[0] and "no Ray cluster" in lines[0], r.stderr
    assert not (tmp_path / "out").exists()                # no sweep folder, no run


def test_a_dead_ray_address_from_the_environment_is_named_too(tmp_path):
    pytest.importorskip("ray")
    port = _dead_port()
    res = cli("sweep", STAND, "--backend", "analytic", "--episodes", "1", "--executor", "ray",
              "--out", tmp_path / "out", env={"RAY_ADDRESS": f"127.0.0.1:{port}"})
    assert res.exit_code == 2 and f"127.0.0.1:{port}" in res.stderr and "RAY_ADDRESS" in res.stderr
    assert not (tmp_path / "out").exists()


def test_probe_ray_address_forms():
    from kickctl.executors import probe_ray_address

    with socket.create_server(("127.0.0.1", 0)) as srv:
        port = srv.getsockname()[1]
        probe_ray_address(f"127.0.0.1:{port}")              # something listens: fine
        probe_ray_address(f"ray://127.0.0.1:{port}")
    probe_ray_address("auto")                                # Ray's own to resolve
    for bad in ("nohostport", "127.0.0.1:x", "http://h:1", ":5"):
        with pytest.raises(ValueError, match="expected"):
            probe_ray_address(bad)
    with pytest.raises(ValueError, match="no Ray cluster at ray://127.0.0.1:1"):
        probe_ray_address("ray://127.0.0.1:1")


# -- bounded learner options -------------------------------------------------------------------------

@pytest.mark.parametrize("override,field,why", [
    ("learner={kind: gp-forward, starts: 1000000000}", "learner.starts", "local optimisation"),
    ("learner={kind: gp-forward, n_restarts_optimizer: 1000}", "learner.n_restarts_optimizer", "restart"),
    ("evaluation.conditions=1000000000", "evaluation.conditions", "kick of every episode"),
])
def test_options_that_would_never_end_are_refused_with_the_reason(override, field, why):
    res = cli("validate", REGIMENS / "one-stage-gp.yaml", "--set", override)
    assert res.exit_code == 2
    assert f"{field}: must be <=" in res.stderr and why in res.stderr, res.stderr
    assert cli("validate", REGIMENS / "one-stage-gp.yaml", "--set", "learner.starts=1000").exit_code == 0


def test_evaluate_conditions_is_bounded_too(tmp_path):
    res = cli("evaluate", tmp_path, "--conditions", "1000000000")
    assert res.exit_code == 2


# -- sweep --dry-run ---------------------------------------------------------------------------------

def test_sweep_dry_run_lists_cells_overrides_and_budget_and_writes_nothing(tmp_path):
    out = tmp_path / "runs"
    args = ["sweep", REGIMENS / "one-stage-improved.yaml", "--grid", "stages.0.tolerance=0.2,0.3",
            "--grid", "learner.min_neighbors=6,10", "--episodes", "3", "--backend", "analytic",
            "--out", out, "--name", "grid", "--dry-run"]
    res = cli(*args)
    assert res.exit_code == 0, res.output
    assert "4 cell(s) x 3 episode(s)" in res.stdout
    assert "01-one-stage-improved-tolerance=0.2-min_neighbors=10" in res.stdout
    assert "stages.0.tolerance=0.2 learner.min_neighbors=10 backend=analytic" in res.stdout
    j = json.loads(cli(*args, "--json").stdout)
    assert j["dry_run"] and len(j["cells"]) == 4 and j["episodes"] == 3
    assert j["planned_trials"] == sum(c["budget"] * 3 for c in j["cells"]) > 0
    assert j["cells"][3]["grid"] == {"stages.0.tolerance": "0.3", "learner.min_neighbors": "10"}
    assert not out.exists()
    # a bad cell is caught by the dry run as by the sweep
    bad = cli("sweep", STAND, "--grid", "stages.0.tolerance=0.1,-1", "--episodes", "1", "--dry-run",
              "--out", out)
    assert bad.exit_code == 2 and "--grid stages.0.tolerance" in bad.stderr
    assert cli("sweep", "--resume", out, "--dry-run").exit_code == 2
    assert not out.exists()


# -- internal text -----------------------------------------------------------------------------------

def test_bridge_with_a_simulator_backend_is_named_plainly(tmp_path):
    res = cli("train", STAND, "--backend", "analytic", "--bridge", "tcp://127.0.0.1:1", "--out", tmp_path)
    assert res.exit_code == 2
    assert err_lines(res) == ["error: --bridge is the hardware backend's; this run is on the analytic backend "
                              "(add --backend hardware, or drop --bridge)"]
    assert "__init__" not in res.stderr and not any(tmp_path.iterdir())


@pytest.mark.parametrize("cmd", [["train", STAND], ["sweep", STAND, "--episodes", "1"],
                                 ["decompose", STAND, "-o", "x.yaml"]])
def test_an_unknown_backend_is_reported_as_the_backend_flag(tmp_path, cmd):
    res = cli(*cmd, "--backend", "nosuch", "--out" if cmd[0] != "decompose" else "--seed",
              tmp_path if cmd[0] != "decompose" else 0)
    assert res.exit_code == 2
    assert err_lines(res) == ["error: --backend must be one of pybullet, analytic, hardware (got 'nosuch')"]


def test_an_unknown_backend_option_names_the_options(tmp_path):
    res = cli("train", STAND, "--backend", "analytic", "--set", "backend_options.bridge=x", "--out", tmp_path)
    assert res.exit_code == 2
    assert "backend_options.bridge: the analytic backend has no option 'bridge' (its options: " in res.stderr
    assert "noise" in res.stderr and "unexpected keyword" not in res.stderr


# -- miscounts -----------------------------------------------------------------------------------------

def test_an_interrupted_episode_counts_the_demonstrations_it_ran():
    from kickctl.backends import make_backend
    from kickctl.regimen import load_regimen
    from kickctl.training.episode import train_episode

    reg = load_regimen(STAND, ["backend=analytic", "demonstrations={perturb: 5, scale: 0.04}"])
    records = []
    with make_backend("analytic", "stand") as be:
        res = train_episode(reg, be, np.random.SeedSequence(0), on_trial=records.append,
                            should_stop=lambda: len(records) >= 3)
    assert res.status == "interrupted" and res.trials_total == 3
    assert [r.kind for r in records] == ["demo"] * 3
    assert res.summary()["demonstrations"] == 3


def test_resuming_a_finished_sweep_reports_the_episodes_evaluated(tmp_path):
    args = ["sweep", STAND, "--backend", "analytic", "--grid", "stages.0.tolerance=0.1,0.2", "--episodes", "2",
            "--out", tmp_path, "--name", "g", "--set", "budget=30"]
    first = cli(*args)
    assert first.exit_code == 0, first.output
    assert "2 cell(s), 4 episode(s) evaluated" in first.stdout
    again = cli("sweep", "--resume", tmp_path / "g")
    assert again.exit_code == 0, again.output
    assert "2 cell(s), 4 episode(s) evaluated (0 by this call)" in again.stdout


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(3)
