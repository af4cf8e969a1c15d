"""kickctl export mlflow and --mlflow, against a real tracking server started here on loopback."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
import yaml

from tests.support.clirun import cli
from tests.support.mlflow_server import _free_port
from tests.support.paths import ROOT

if TYPE_CHECKING:
    from mlflow.tracking import MlflowClient

# (MLflow is imported by the tests that use it, not at collection: 3 s of every pytest-xdist worker's start,
# while one worker runs this file)
pytestmark = pytest.mark.skipif(importlib.util.find_spec("mlflow") is None,
                                reason="MLflow is not installed (pip install -e '.[mlflow]')")


def _client(uri: str) -> MlflowClient:
    """An MLflow client of the tracking server at ``uri``."""
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


STAND = ROOT / "regimens" / "stand-kick.yaml"


@pytest.fixture(scope="module")
def server(request, tmp_path_factory):
    """``mlflow server`` on a SQLite store, on loopback (tests/support/mlflow_server.py): its URI once it answers.

    The one tests/conftest.py started early (by pytest-xdist's controller, which stops it at the session's end;
    or, with ``-n0``, by this process), else one started here and stopped (its process group) at the end."""
    from tests.support import mlflow_server

    uri = getattr(request.config, "workerinput", {}).get("kickctl_mlflow_uri")
    if uri is not None:
        yield mlflow_server.wait_for(uri)
        return
    srv = getattr(request.config, "kickctl_mlflow_server", None)
    if srv is None:
        srv = mlflow_server.start(tmp_path_factory.mktemp("mlflow"))
    request.config.kickctl_mlflow_server = None
    try:
        yield srv.wait()
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    res = cli("train", STAND, "--backend", "analytic", "--episodes", 3, "--seed", 4, "--set", "evaluation.conditions=8",
              "--out", out, "--name", "r")
    assert res.exit_code == 0, res.stderr
    assert cli("evaluate", out / "r").exit_code == 0
    assert cli("evaluate", out / "r", "--at", "5,10").exit_code == 0
    return out / "r"


def _server_state(client: MlflowClient, experiment: str) -> dict:
    """Every run of the experiment, keyed by (kickctl run, episode): tags, params, and every metric's points."""
    exp = client.get_experiment_by_name(experiment)
    state = {}
    for r in client.search_runs([exp.experiment_id], max_results=1000):
        key = (r.data.tags.get("kickctl.run_id"), r.data.tags.get("kickctl.episode"))
        assert key not in state, f"two MLflow runs for {key}"
        state[key] = {"id": r.info.run_id, "tags": r.data.tags, "params": r.data.params, "status": r.info.status,
                      "end": r.info.end_time,
                      "metrics": {k: sorted((m.step, m.value) for m in client.get_metric_history(r.info.run_id, k))
                                  for k in r.data.metrics}}
    return state


def _records(run: Path, ep: int) -> list[dict]:
    return [json.loads(line) for line in (run / "episodes" / f"{ep:03d}" / "trials.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def exported(server, run_dir):
    """The run exported once, to experiment "one"."""
    res = cli("export", "mlflow", run_dir, "--tracking-uri", server, "--experiment", "one", "--json")
    assert res.exit_code == 0, res.stderr
    return json.loads(res.stdout)


def test_export_logs_a_parent_per_run_and_a_nested_run_per_episode(server, run_dir, exported):
    assert exported["runs_created"] == 4
    client = _client(server)
    state = _server_state(client, "one")
    info = json.loads((run_dir / "run.json").read_text())
    key = f"{info['name']}@{info['start']}"
    assert set(state) == {(key, None), (key, "0"), (key, "1"), (key, "2")}
    parent = state[(key, None)]
    regimen = yaml.safe_load((run_dir / "regimen.yaml").read_text())
    for ep in range(3):
        child = state[(key, str(ep))]
        assert child["tags"]["mlflow.parentRunId"] == parent["id"]
        assert child["tags"]["seed"] == "4" and child["tags"]["backend"] == "analytic"
        assert child["tags"]["commit"] == str(info["git"]["commit"])
        # params: the resolved regimen, flattened
        assert child["params"]["stages.0.tolerance"] == str(regimen["stages"][0]["tolerance"])
        assert child["params"]["learner.max_neighbors"] == str(regimen["learner"]["max_neighbors"])
        assert child["params"]["budget"] == str(regimen["budget"]) and child["params"] == parent["params"]
        # metrics: the error of every trial at its index, read from the log itself
        recs = _records(run_dir, ep)
        assert child["metrics"]["error"] == [(r["trial"], r["error"]) for r in recs if r["error"] is not None]
        ev = json.loads((run_dir / "episodes" / f"{ep:03d}" / "evaluation.json").read_text())
        assert child["metrics"]["eval_mean_error"] == [(0, pytest.approx(ev["mean_error"]))]
        assert child["metrics"]["trials_total"] == [(0, len(recs))]
        curve = json.loads((run_dir / "episodes" / f"{ep:03d}" / "curve.json").read_text())
        assert [s for s, _ in child["metrics"]["curve_mean_error"]] == [p["trials"] for p in curve["points"]
                                                                        if p.get("mean_error") is not None]
        # artifacts: the trial log, byte for byte
        names = {Path(a.path).name for a in client.list_artifacts(child["id"])}
        assert {"trials.jsonl", "evaluation.json", "summary.json"} <= names
        got = Path(client.download_artifacts(child["id"], "trials.jsonl", str(run_dir.parent)))
        assert got.read_bytes() == (run_dir / "episodes" / f"{ep:03d}" / "trials.jsonl").read_bytes()
        got.unlink()
        assert child["status"] == "FINISHED"
    summary = json.loads((run_dir / "summary.json").read_text())
    trials = [e["trials_total"] for e in summary["episodes"]]
    assert parent["metrics"]["trials_total_mean"] == [(0, pytest.approx(sum(trials) / 3))]
    assert {Path(a.path).name for a in client.list_artifacts(parent["id"], "figures")} == \
        {p.name for p in (run_dir / "figures").glob("*.png")}


def test_exporting_twice_changes_nothing(server, run_dir, exported):
    client = _client(server)
    before = _server_state(client, "one")
    res = cli("export", "mlflow", run_dir, "--tracking-uri", server, "--experiment", "one", "--json")
    assert res.exit_code == 0
    assert {k: json.loads(res.stdout)[k] for k in ("runs_created", "metric_points", "artifacts")} == \
        {"runs_created": 0, "metric_points": 0, "artifacts": 0}
    after = _server_state(client, "one")
    assert after == before  # same runs, tags, params, statuses, end times, and metric points
    assert sum(len(v) for s in after.values() for v in s["metrics"].values()) > 100


def test_a_sweep_exports_every_cell_and_live_logging_leaves_nothing_to_export(server, tmp_path):
    env = {"MLFLOW_EXPERIMENT_NAME": "live"}
    res = cli("sweep", STAND, "--backend", "analytic", "--grid", "stages.0.tolerance=0.05,0.1", "--episodes", 1,
              "--set", "evaluation.conditions=5", "--out", tmp_path, "--name", "sw", "--mlflow", server, env=env)
    assert res.exit_code == 0, res.stderr
    client = _client(server)
    live = _server_state(client, "live")
    assert len(live) == 2 + 2
    assert {s["tags"].get("sweep") for s in live.values()} == {"sw"}
    # what --mlflow logged as it went is all an export would: exporting adds nothing
    res = cli("export", "mlflow", tmp_path / "sw", "--tracking-uri", server, "--experiment", "live", "--json")
    done = json.loads(res.stdout)
    assert (done["runs_created"], done["metric_points"], done["artifacts"]) == (0, 0, 0)
    # and it is what a fresh export of the finished sweep gives
    assert cli("export", "mlflow", tmp_path / "sw", "--tracking-uri", server, "--experiment", "fresh").exit_code == 0
    fresh = _server_state(client, "fresh")
    assert {k: (v["params"], v["metrics"]) for k, v in fresh.items()} == \
        {k: (v["params"], v["metrics"]) for k, v in live.items()}


def test_train_with_mlflow_logs_the_run(server, tmp_path):
    res = cli("train", STAND, "--backend", "analytic", "--episodes", 1, "--out", tmp_path, "--name", "t",
              "--mlflow", server, "--no-figures", env={"MLFLOW_EXPERIMENT_NAME": "train"})
    assert res.exit_code == 0, res.stderr
    state = _server_state(_client(server), "train")
    (child,) = [s for k, s in state.items() if k[1] == "0"]
    assert [s for s, _ in child["metrics"]["error"]] == [r["trial"] for r in _records(tmp_path / "t", 0)
                                                         if r["error"] is not None]


def test_bad_input_exit_2_and_no_server_exit_1(tmp_path):
    res = cli("export", "mlflow", tmp_path / "nothing", "--tracking-uri", "http://127.0.0.1:9")
    assert res.exit_code == 2 and "no run or sweep at" in res.stderr and res.stderr.count("\n") == 1
    (tmp_path / "empty").mkdir()
    res = cli("export", "mlflow", tmp_path / "empty", "--tracking-uri", "http://127.0.0.1:9")
    assert res.exit_code == 2 and "neither a run" in res.stderr


def test_an_unreachable_server_is_one_line_and_exit_1_before_any_trial(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "0")
    port = _free_port()  # nothing listens there
    res = cli("train", STAND, "--backend", "analytic", "--out", tmp_path, "--name", "x",
              "--mlflow", f"http://127.0.0.1:{port}")
    assert res.exit_code == 1 and res.stderr.count("\n") == 1 and "MLflow tracking server" in res.stderr
    assert not (tmp_path / "x").exists()


#: about the seconds this file's tests take once the server is up; its fixture waits for the server that
#: tests/conftest.py starts at collection, so the file is put after the costlier ones (it waited 12 s when
#: its mark was the 19 s the file took with the wait): tests/conftest.py runs the costliest files first
pytestmark = [pytestmark, pytest.mark.cost(8)]
