"""kickctl sweep: cells are ordinary runs, identical to kickctl train with the same overrides, on either
executor; a killed sweep resumes to identical logs; bad grid input is refused before any trial runs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from kickctl.sweeps import parse_grid, plan_cells, split_values
from tests.support.clirun import cli
from tests.support.paths import ROOT
from tests.support.processes import wait_for_lines

ROLLING = ROOT / "tests" / "data" / "rolling-analytic.yaml"  # the paper's four stages on the analytic backend
#: every cell's budget: long enough for the kills below (150 trials into an episode), half the file's 400
BUDGET = ["--set", "budget=200"]
GRID = ["--grid", "stages.3.tolerance=0.4,0.6", *BUDGET]


def logs(run: Path) -> dict[str, bytes]:
    return {p.parent.name: p.read_bytes() for p in sorted((run / "episodes").glob("*/trials.jsonl"))}


def cell_dirs(sweep: Path) -> list[Path]:
    return [sweep / c["run"] for c in json.loads((sweep / "sweep.json").read_text())["cells"]]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """kickctl train of the two cells' regimens: the reference logs."""
    out = tmp_path_factory.mktemp("train")
    refs = []
    for tol in ("0.4", "0.6"):
        res = cli("train", ROLLING, "--set", f"stages.3.tolerance={tol}", *BUDGET, "--seed", 5, "--episodes", 2,
                  "--out", out, "--name", f"t{tol}", "--no-figures")
        assert res.exit_code == 0, res.stderr
        refs.append(logs(out / f"t{tol}"))
    return refs


# -- grid parsing -----------------------------------------------------------------------

def test_grid_values_split_at_top_level_commas_only():
    assert split_values("0.2,0.3") == ["0.2", "0.3"]
    assert split_values("[loft],[loft, speed]") == ["[loft]", "[loft, speed]"]
    assert split_values("{a: 1, b: [2, 3]},x") == ["{a: 1, b: [2, 3]}", "x"]
    assert split_values("'a,b',c") == ["'a,b'", "c"]


def test_cells_are_the_cross_product_of_regimens_and_grid_values_in_a_fixed_order():
    grid = parse_grid(["a.b=1,2", "c=x,y,z"])
    cells = plan_cells(["r1.yaml", "r2.yaml"], grid)
    assert len(cells) == 12 and len({c.name for c in cells}) == 12
    assert [c.grid for c in cells[:3]] == [(("a.b", "1"), ("c", "x")), (("a.b", "1"), ("c", "y")),
                                          (("a.b", "1"), ("c", "z"))]
    assert cells[0].name == "00-r1-b=1-c=x" and cells[6].regimen == "r2.yaml"
    assert cells[1].overrides(["budget=9"], 3, "analytic") == ["budget=9", "a.b=1", "c=y", "seed=3", "backend=analytic"]


# -- a driver process and its children ----------------------------------------------------------

def _start(args, env=None):
    return subprocess.Popen([sys.executable, "-m", "kickctl.cli", *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out]


def _wait_gone(pids, timeout=15.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        alive = [p for p in pids if Path(f"/proc/{p}").exists()
                 and Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0] not in "ZX"]
        if not alive:
            return
        time.sleep(0.1)
    raise AssertionError(f"processes {alive} outlived their killed parent")


@pytest.fixture(scope="module")
def ray_cluster():
    """A local Ray instance for the module (start-up costs seconds): its address, for --address."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


# -- identical to kickctl train, killed and resumed ------------------------------------------
# One sweep per executor is both checks: its first cell runs uninterrupted, its driver is then killed in the
# second cell's first episode, and the resumed sweep's cells must log exactly what kickctl train logs. (A
# separate uninterrupted sweep per executor, as before, cost about 22 s of the suite for no path not run here.)

@pytest.mark.parametrize("executor", ["local", "ray"])
def test_a_killed_sweep_resumes_to_what_train_logs(tmp_path, trained, executor, request):
    # local: evaluated as it goes; ray: --no-evaluate, which the resumed sweep does not inherit
    extra = ["--executor", "ray", "--address", request.getfixturevalue("ray_cluster")] if executor == "ray" else []
    args = ["sweep", ROLLING, *GRID, "--episodes", 2, "--seed", 5, "--jobs", 2, "--out", tmp_path, "--name", "k",
            *(["--no-evaluate"] if executor == "ray" else []), *extra]
    proc = _start(args)
    sweep = tmp_path / "k"
    # kill the driver while the second cell's first episode is half done
    wait_for_lines(sweep / "01-rolling-analytic-tolerance=0.6" / "episodes" / "000" / "trials.jsonl", 150, proc,
                   timeout=180.0)  # generous: Ray starts slowly on a loaded machine
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    _wait_gone(workers)  # the killed driver's pool workers do not outlive it
    res = cli("compare-runs", sweep, "--json")
    assert json.loads(res.stdout)["sweep"]["status"] == "crashed"
    res = cli("sweep", "--resume", sweep, "--jobs", 2, *extra)
    assert res.exit_code == 0, res.stderr
    record = json.loads((sweep / "sweep.json").read_text())
    assert record["status"] == "completed" and record["resumed"][0]["was"] == "crashed"
    assert record["seed"] == 5 and record["episodes"] == 2
    assert [c["overrides"] for c in record["cells"]] == [{"stages.3.tolerance": 0.4}, {"stages.3.tolerance": 0.6}]
    assert all(c["status"] == "completed" and c["evaluated"] for c in record["cells"])
    for run, ref in zip(cell_dirs(sweep), trained):
        assert logs(run) == ref
        for ep in ("000", "001"):   # every cell's every episode is evaluated, and ended as an episode ends
            assert (run / "episodes" / ep / "evaluation.json").is_file()
            assert json.loads((run / "episodes" / ep / "summary.json").read_text())["status"] in (
                "completed", "not_converged")
        assert json.loads((run / "run.json").read_text())["overrides"] == [
            "budget=200", f"stages.3.tolerance={run.name.rsplit('=', 1)[1]}", "seed=5"]
    # compare-runs SWEEPDIR: one row per cell, keyed by the grid value
    table = json.loads(cli("compare-runs", sweep, "--json").stdout)["sweep"]
    assert [r["values"] for r in table["cells"]] == [{"stages.3.tolerance": 0.4}, {"stages.3.tolerance": 0.6}]
    assert all(r["metrics"]["mean_error"]["n"] == 2 for r in table["cells"])


def test_a_ray_worker_killed_mid_episode_is_retried_to_the_same_trials(tmp_path, trained, ray_cluster):
    """A lost task is retried: the worker process is killed from outside while it trains."""
    proc = _start(["sweep", ROLLING, "--grid", "stages.3.tolerance=0.4", *BUDGET, "--episodes", 2, "--seed", 5,
                   "--executor", "ray", "--address", ray_cluster, "--jobs", 1, "--out", tmp_path, "--name", "w",
                   "--no-evaluate"])
    log = tmp_path / "w" / "00-rolling-analytic-tolerance=0.4" / "episodes" / "000" / "trials.jsonl"
    wait_for_lines(log, 20, proc, timeout=180.0)
    # an analytic episode takes about a second on a quiet machine: look for the worker running it until
    # one is seen (a worker between tasks is titled ray::IDLE), rather than once after a fixed count; two
    # episodes, so that one is still running if the first ends before it is seen (with one, it was missed on
    # a fresh clone)
    pids, t0 = [], time.monotonic()
    while not pids and proc.poll() is None and time.monotonic() - t0 < 60:
        pids = subprocess.run(["pgrep", "-f", "ray::_ray_episode"], capture_output=True, text=True).stdout.split()
    assert pids, "no Ray worker running an episode"
    for pid in pids:
        os.kill(int(pid), signal.SIGKILL)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert logs(tmp_path / "w" / "00-rolling-analytic-tolerance=0.4") == trained[0]


# -- refused before any trial -----------------------------------------------------------------

@pytest.mark.parametrize("grid, message", [
    ("stages.3.tolerence=0.4,0.6", "--grid stages.3.tolerence: unknown field; did you mean 'tolerance'?"),
    ("stages.3.tolerance=0.4,-1", "--grid stages.3.tolerance: must be > 0 (got -1)"),
    ("stages.9.tolerance=0.4", "--grid stages.9.tolerance: no item 9 in stages"),
    ("stages.3.tolerance", "expected KEY=V1,V2,..."),
    ("stages.3.tolerance=0.4,,0.5", "a value is empty"),
    ("stages.0.h=[yaw],[bogus]", "--grid stages.0.h"),
])
def test_bad_grid_input_is_refused_before_any_trial(tmp_path, grid, message):
    res = cli("sweep", ROLLING, "--grid", grid, "--episodes", 1, "--out", tmp_path, "--name", "bad")
    assert res.exit_code == 2, res.output
    assert message in res.stderr, res.stderr
    assert not (tmp_path / "bad").exists()  # nothing was made, let alone run


def test_hardware_is_refused_on_ray(tmp_path):
    res = cli("sweep", ROOT / "regimens" / "stand-kick.yaml", "--backend", "hardware", "--episodes", 1,
              "--executor", "ray", "--out", tmp_path)
    assert res.exit_code == 2 and "one robot" in res.stderr
    assert not any(tmp_path.iterdir())


# -- evaluations written as they end ----------------------------------------------------------

class _Interrupted(Exception):
    pass


@pytest.fixture(scope="module")
def three_episodes(tmp_path_factory):
    """A trained run of three episodes, not evaluated (each test evaluates a copy)."""
    out = tmp_path_factory.mktemp("three")
    res = cli("train", ROLLING, "--seed", 5, "--episodes", 3, "--set", "budget=120", "--out", out, "--name", "e",
              "--no-figures")
    assert res.exit_code == 0, res.stderr
    return out / "e"


@pytest.mark.parametrize("executor", ["in-process", "pool", "ray"])
def test_an_interrupted_evaluation_keeps_the_evaluations_that_had_ended(tmp_path, executor, request, three_episodes):
    """evaluate_jobs writes each evaluation.json as its evaluation ends, not all at the end: a call
    interrupted after the first result leaves that episode's file, equal to an uninterrupted one's."""
    import shutil

    from kickctl.executors import InProcess, LocalPool, RayExecutor
    from kickctl.regimen import load_regimen
    from kickctl.runs import Run
    from kickctl.training import evaluate_jobs, evaluation_jobs

    shutil.copytree(three_episodes, tmp_path / "e")
    run = Run.open(tmp_path / "e")
    jobs = evaluation_jobs(run, load_regimen(run.regimen_yaml))
    reference = evaluate_jobs(InProcess(), jobs)
    assert len(reference) == 3
    files = [run.episode_dir(i) / "evaluation.json" for i in range(3)]
    for f in files:
        f.unlink()

    inner = {"in-process": lambda: InProcess(), "pool": lambda: LocalPool(2),
             "ray": lambda: RayExecutor(address=request.getfixturevalue("ray_cluster"))}[executor]()

    class StopsAfterOne:
        def evaluate(self, jobs, on_result=None):
            def told(key, result):
                on_result(key, result)
                raise _Interrupted
            return inner.evaluate(jobs, on_result=told)

    with pytest.raises(_Interrupted):
        evaluate_jobs(StopsAfterOne(), jobs)
    written = [i for i, f in enumerate(files) if f.is_file()]
    assert len(written) == 1
    def timeless(e):
        return {k: v for k, v in json.loads(json.dumps(e)).items() if k != "evaluated_at"}
    assert timeless(run.evaluation(written[0])) == timeless(reference[(str(run.path), written[0])])


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(52)
