"""A run resumes, and a Ray task continues, on a machine whose floating point differs.

Another x86-64 CPU is stood in for by other OpenBLAS kernels and numpy dispatching to other
SIMD code, set before numpy is imported (so in a fresh process: a subprocess, or a Ray worker
started with those variables). Its values differ from this machine's in the last bits; a log
written on one machine must still be continued on the other: each logged trial re-derived
there, checked by the replay comparator, and then used as logged.
"""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.support.paths import ROOT

ROLLING = ROOT / "tests" / "data" / "rolling-analytic.yaml"  # the paper's four stages on the analytic backend

#: stand-ins for other CPUs (see benchmarks/bench_replay.py, which measures what they move)
OTHER_CPUS = {
    "sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge",
                    "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"},
    "zen": {"OPENBLAS_CORETYPE": "Zen", "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"},
    "haswell": {"OPENBLAS_CORETYPE": "Haswell"},
}


def _env(setting: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")}
    env.update(OTHER_CPUS.get(setting, {}))
    return env


def _kickctl(setting, *args, **kw):
    return subprocess.Popen([sys.executable, "-m", "kickctl.cli", *map(str, args)], cwd=ROOT, env=_env(setting),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _killed_after(log: Path, n: int, proc) -> None:
    t0 = time.monotonic()
    while not (log.exists() and log.read_bytes().count(b"\n") >= n):
        if proc.poll() is not None:
            raise AssertionError(f"ended before {n} trials: {proc.stderr.read()}")
        assert time.monotonic() - t0 < 120, "timed out"
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    proc.wait()


@functools.lru_cache(maxsize=None)
def _fingerprint(setting) -> dict:
    """The machine fingerprint a process with ``setting``'s CPU kernels reports (one process per setting)."""
    out = subprocess.run([sys.executable, "-c", "import json; from kickctl.runs import machine_fingerprint; "
                          "print(json.dumps(machine_fingerprint()))"], env=_env(setting), capture_output=True,
                         text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout)


def _other_than(setting) -> str:
    """The first stand-in whose floating point differs from ``setting``'s on this machine (on an AMD Zen,
    OpenBLAS's Zen kernels are the native ones, so "zen" is no other CPU there)."""
    own = _fingerprint(setting)
    return next(s for s in ("zen", "haswell", "sandybridge") if _fingerprint(s) != own)


@pytest.mark.parametrize("first, then", [("sandybridge", None), (None, "other")])
def test_a_run_killed_on_one_cpu_resumes_on_another(tmp_path, first, then):
    then = _other_than(first) if then == "other" else then
    assert _fingerprint(first) != _fingerprint(then)  # the two really compute differently
    proc = _kickctl(first, "train", ROLLING, "--out", tmp_path, "--name", "k", "--seed", 11, "--no-figures")
    log = tmp_path / "k" / "episodes" / "000" / "trials.jsonl"
    _killed_after(log, 150, proc)
    before = log.read_bytes()
    killed_at = before.count(b"\n")
    proc = _kickctl(then, "train", "--resume", tmp_path / "k", "--no-figures")
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    after = log.read_bytes()
    assert after.startswith(before[: before.rfind(b"\n") + 1])  # the lines logged before the kill, unchanged
    summary = json.loads((tmp_path / "k" / "episodes" / "000" / "summary.json").read_text())
    assert summary["status"] in ("completed", "not_converged") and summary["resumed_after"] == killed_at
    assert summary["trials_total"] == after.count(b"\n") > killed_at
    assert summary["machine"] == _fingerprint(then)  # the resumed part was trained by the other machine


def test_a_changed_log_is_still_refused_on_another_cpu(tmp_path):
    proc = _kickctl("haswell", "train", ROLLING, "--out", tmp_path, "--name", "k", "--seed", 11, "--no-figures")
    log = tmp_path / "k" / "episodes" / "000" / "trials.jsonl"
    _killed_after(log, 60, proc)
    lines = log.read_text().splitlines()
    rec = json.loads(lines[40])
    rec["h"][1] += 1e-3 * 10.0  # 1e-3 of the swing speed's range: another kick, not rounding
    lines[40] = json.dumps(rec, sort_keys=True, separators=(",", ":"))
    log.write_text("\n".join(lines) + "\n")
    proc = _kickctl(None, "train", "--resume", tmp_path / "k", "--no-figures")
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 1
    assert "logged trial 40: h[1] is" in out + err and "of the component's range" in out + err


def test_a_ray_task_continues_on_a_worker_with_other_cpu_settings(tmp_path):
    """What a retried Ray task does: it replays what the trial store holds of its episode (here written on
    another CPU, as by a dead attempt on another node) and continues it, on a worker whose CPU differs."""
    ray = pytest.importorskip("ray")
    from kickctl.executors.ray import _ray_episode, _TrialStore
    from kickctl.regimen import load_regimen
    from kickctl.runs import Run
    from kickctl.training import episode_jobs

    proc = _kickctl("sandybridge", "train", ROLLING, "--out", tmp_path, "--name", "k", "--seed", 11,
                    "--no-figures")
    log = tmp_path / "k" / "episodes" / "000" / "trials.jsonl"
    _killed_after(log, 120, proc)
    run = Run.open(tmp_path / "k")
    lines = [r.line() for r in run.trials(0)]
    job = episode_jobs(run, load_regimen(run.regimen_yaml), episodes=[0])[0]
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        store = ray.remote(num_cpus=0)(_TrialStore).remote()
        ray.get(store.open.remote(job.key, lines))
        task = ray.remote(num_cpus=1, max_retries=0)(_ray_episode).options(
            runtime_env={"env_vars": OTHER_CPUS["zen"]})
        summary = ray.get(task.remote(job, store), timeout=300)
        got, mismatch = ray.get(store.since.remote({}))
    finally:
        ray.shutdown()
    assert summary["status"] in ("completed", "not_converged"), summary.get("error")
    assert summary["resumed_after"] == len(lines) and not mismatch
    assert got[job.key][: len(lines)] == lines and len(got[job.key]) == summary["trials_total"] > len(lines)
    assert summary["machine"] == _fingerprint("zen") != _fingerprint("sandybridge")  # it ran with the other kernels


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(22)
