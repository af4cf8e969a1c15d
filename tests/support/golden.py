"""Recorded episodes, replayed: the trial logs a restructuring must leave unchanged.

Each case is a ``kickctl train`` command line (and optionally ``kickctl evaluate``),
run in-process. ``python -m tests.support.golden --record [NAME ...]`` runs it and
stores what it wrote in ``tests/data/golden/NAME.json.gz``: the resolved regimen,
the seed, every episode's trial log line for line, its summary and evaluation, and
the fingerprint of the recording machine (:func:`kickctl.runs.machine_fingerprint`).
Re-record only for a deliberate, explained change of behaviour; a change of a case's
regimen file (or of a file it extends) is one, and tests/integration/test_golden.py names the case
whose recorded regimen is no longer what its command line resolves to.

:func:`replay_case` is teacher-forced replay of a recording: each episode is run
again with its log as ``replay`` and ``rerun=True``, so every decision is
re-derived from the logged prefix, every outcome is run again on its backend, and
both are checked by the replay comparator (:mod:`kickctl.record`): decisions
equal, values within :data:`~kickctl.record.REPLAY_TOLERANCE` of their ranges,
outcomes within atol + rtol, and each hyper-parameter refit a recording kept (trial record
version 2) optimised again and checked against it. The episode must then end exactly where the log
ends, with the recorded summary, and the model rebuilt from the log must
evaluate as recorded (within :data:`EVALUATION_RTOL`). On the recording machine
(same fingerprint) every comparison is exact, which is the byte-for-byte check
of a free-running episode: an exact replay re-derives exactly what was logged.

Hardware trials carry the client's session-dependent trial id (``outcome.info.trial_id``);
the comparator leaves it out.
"""

from __future__ import annotations

import contextlib
import gzip
import json
import re
import sys
from pathlib import Path

from tests.support.paths import DATA, REGIMENS

GOLDEN = DATA / "golden"
R = REGIMENS

#: how far a replayed evaluation's numbers may be from the recorded ones on another machine,
#: relative to max(1, |value|): the model rebuilt from the log predicts what the recording's did
#: but for one machine's rounding, and each evaluation kick's error moves with it. Measured by
#: ``benchmarks/bench_replay.py`` under three other BLAS/SIMD settings: at most 2.6e-10 (a
#: condition's h), 8.4e-11 (a kick's error), 4e-12 (a mean or worst error); 1e-6 is the replay
#: tolerance of the trials, four orders above that
EVALUATION_RTOL = 1e-6

#: name -> train args, evaluate?, the emulated cell ("bridge"), the case whose run it starts from ("init_from"),
#: and whether its outcomes can be re-run on another machine ("outcomes_portable", default True): the
#: emulated cell's motion-capture fit rejects frames iteratively, a choice that rounding on another
#: BLAS can change (measured with benchmarks/bench_replay.py: 53 of 56 frames against 55 of 58, the
#: crossing millimetres apart), so on another machine those cases replay their decisions against the
#: logged outcomes, and only the recording machine runs them on the cell again
CASES: dict[str, dict] = {
    "pybullet-stand-kick": {"args": [R / "stand-kick.yaml", "--episodes", 1], "evaluate": True},
    "pybullet-stand-noisy-improved": {"args": [R / "stand-kick-noisy-improved.yaml", "--episodes", 2, "--seed", 3],
                                      "evaluate": True},
    "pybullet-stand-noisy": {"args": [R / "stand-kick-noisy.yaml", "--set", "budget=60", "--seed", 5]},
    "pybullet-one-stage-improved": {"args": [R / "one-stage-improved.yaml", "--set", "budget=120"],
                                    "evaluate": True},
    "pybullet-paper-4stage-improved": {"args": [R / "paper-4stage-improved.yaml", "--set", "budget=220", "--seed", 2]},
    "pybullet-paper-4stage": {"args": [R / "paper-4stage.yaml", "--set", "budget=150", "--seed", 4]},
    "analytic-paper-4stage": {"args": [R / "paper-4stage.yaml", "--backend", "analytic", "--episodes", 2,
                                       "--set", "budget=500", "--seed", 7], "evaluate": True},
    "analytic-one-stage-improved": {"args": [R / "one-stage-improved.yaml", "--backend", "analytic", "--seed", 1],
                                    "evaluate": True},
    "analytic-stand-stochastic-noise": {"args": [R / "stand-kick.yaml", "--backend", "analytic", "--seed", 9,
                                                 "--set", "stages.0.strategy=stochastic",
                                                 "--set", "backend_options={noise: 0.01, outlier_rate: 0.05}"],
                                        "evaluate": True},
    "analytic-zero-beat": {"args": [R / "zero-beat.yaml", "--backend", "analytic", "--set", "budget=400"]},
    "pybullet-one-stage-informative": {"args": [R / "one-stage-improved.yaml", "--set", "budget=120", "--seed", 6,
                                                "--set", "stages.0.goal_sampling=informative"], "evaluate": True},
    "pybullet-auto-rolling": {"args": [R / "auto-rolling.yaml", "--set", "budget=90", "--seed", 8], "evaluate": True},
    "hardware-emulated-noisy": {"args": [R / "stand-kick.yaml", "--backend", "hardware", "--set", "budget=40"],
                                "bridge": "noisy", "outcomes_portable": False},
    "hardware-emulated-quiet": {"args": [R / "stand-kick.yaml", "--backend", "hardware", "--set", "budget=40"],
                                "bridge": "quiet", "outcomes_portable": False},
    # issue 13: moved goals, tasks that draw the goal per trial, --init-from
    "pybullet-stand-moved-goal": {"args": [R / "stand-kick.yaml", "--set", "goal.distance=3.6", "--seed", 6],
                                  "evaluate": True},
    "pybullet-rolling-6d": {"args": [R / "rolling-6d.yaml", "--set", "budget=80", "--seed", 1], "evaluate": True},
    "analytic-rolling-6d": {"args": [R / "rolling-6d.yaml", "--backend", "analytic", "--set", "budget=200",
                                     "--seed", 3], "evaluate": True},
    "pybullet-rolling-5d-staged": {"args": [R / "rolling-5d-staged.yaml", "--set", "budget=250", "--seed", 2]},
    "analytic-stand-init-from": {"args": [R / "stand-kick.yaml", "--backend", "analytic", "--set", "goal.distance=3.6",
                                          "--set", "budget=100", "--seed", 2, "--episodes", 2],
                                 "init_from": "analytic-stand-stochastic-noise", "evaluate": True},
    "pybullet-rolling-relearn": {"args": [R / "one-stage-relearn.yaml", "--set", "goal.distance=11", "--set",
                                          "budget=60"], "init_from": "pybullet-one-stage-improved", "evaluate": True},
    # issue 19: the default learner, the GP forward model (each task's default regimen, short budgets)
    "analytic-one-stage-gp": {"args": [R / "one-stage-gp.yaml", "--backend", "analytic", "--set", "budget=60",
                                       "--seed", 2], "evaluate": True},
    "pybullet-stand-noisy-gp": {"args": [R / "stand-kick-noisy-gp.yaml", "--set", "budget=30", "--seed", 4],
                                "evaluate": True},
}


@contextlib.contextmanager
def bridge(kind: str | None):
    """An emulated cell of the case's kind (its address), or nothing."""
    if kind is None:
        yield None
        return
    from kickctl.backends.hardware.emulator import NOISY_TRACKER, QUIET_TRACKER, EmulatedCell, PyBulletWorld

    tracker = NOISY_TRACKER if kind == "noisy" else QUIET_TRACKER
    with EmulatedCell(PyBulletWorld, tracker=tracker, seed=1) as cell:
        yield cell.address


def _without_time(ev: dict) -> dict:
    return {k: v for k, v in ev.items() if k != "evaluated_at"}


def run_case(name: str, out: Path) -> Path:
    """Run one case with the CLI into ``out/name`` (its init_from case first); the run's path."""
    from typer.testing import CliRunner

    from kickctl.cli import app

    case = CASES[name]
    if (out / name).exists():  # run already, as another case's init_from
        return out / name
    if case.get("init_from") and not (out / case["init_from"]).exists():
        run_case(case["init_from"], out)
    with bridge(case.get("bridge")) as address:
        extra = ["--bridge", address] if address else []
        if case.get("init_from"):
            extra += ["--init-from", str(out / case["init_from"])]
        args = ["train", *map(str, case["args"]), *extra, "--out", str(out), "--name", name, "--no-figures"]
        res = CliRunner().invoke(app, args)
        if res.exit_code != 0:
            raise AssertionError(f"{name}: kickctl {' '.join(args)} exited {res.exit_code}: {res.output}")
        if case.get("evaluate"):
            res = CliRunner().invoke(app, ["evaluate", str(out / name), "--json"])
            if res.exit_code != 0:
                raise AssertionError(f"{name}: evaluate exited {res.exit_code}: {res.output}")
    return out / name


def recording_of(run_dir: Path) -> dict:
    """What a golden file stores of a run."""
    from kickctl.runs import Run, machine_fingerprint, read_log

    run = Run.open(run_dir)
    info = run.info()
    episodes = []
    for i in range(run.episodes()):
        ev = run.evaluation(i)
        episodes.append({"lines": [r.line() for r in read_log(run.trials_path(i))],
                         "summary": run.episode_summary(i),
                         "evaluation": None if ev is None else _without_time(ev)})
    return {"regimen": run.regimen_yaml.read_text(encoding="utf-8"), "seed_entropy": int(info["seed_entropy"]),
            "trial_record_version": run.record_version(), "init_from": info.get("init_from"),
            "episodes": episodes, "fingerprint": machine_fingerprint()}


def path_of(name: str) -> Path:
    return GOLDEN / f"{name}.json.gz"


def load(name: str) -> dict:
    with gzip.open(path_of(name), "rt", encoding="utf-8") as f:
        return json.load(f)


def record(name: str, out: Path) -> None:
    rec = {"case": name, **recording_of(run_case(name, out))}
    GOLDEN.mkdir(parents=True, exist_ok=True)
    data = json.dumps(rec, sort_keys=True, separators=(",", ":")).encode()
    with open(path_of(name), "wb") as f:  # mtime 0: the same recording gives the same file
        with gzip.GzipFile(fileobj=f, mode="wb", mtime=0, compresslevel=9) as gz:
            gz.write(data)


def replay_case(name: str, *, exact: bool | None = None, worst: dict | None = None) -> dict:
    """Teacher-forced replay of the recording of case ``name`` (see the module docstring).

    ``exact``: compare exactly (default: when this machine's fingerprint is the recording's).
    ``worst``: a dict the comparator fills with the largest deviation seen per field (a fraction
    of the field's range; ``benchmarks/bench_replay.py``), with a tolerance that lets any value pass.
    Raises ReplayMismatch or AssertionError naming the case, episode, trial and field; returns a
    small report.
    """
    import math


    from kickctl.evaluation import Carried, evaluate_episode
    from kickctl.record import ReplayComparator, ReplayMismatch, as_records, log_entry
    from kickctl.regimen import regimen_from_text
    from kickctl.runs import machine_fingerprint
    from kickctl.tasks import task_of
    from kickctl.training import BackendSpec, build_backend, seeds_for
    from kickctl.training.episode import train_episode

    rec = load(name)
    case = CASES[name]
    same_machine = rec["fingerprint"] == machine_fingerprint()
    exact = same_machine if exact is None else exact
    reg = regimen_from_text(rec["regimen"], f"{name}/regimen.yaml").regimen
    src = load(case["init_from"]) if case.get("init_from") else None
    src_reg = regimen_from_text(src["regimen"], "init/regimen.yaml").regimen if src else None
    n = len(rec["episodes"])
    seeds = seeds_for(rec["seed_entropy"], n)
    report = {"case": name, "exact": exact, "trials": 0}
    with bridge(case.get("bridge")) as address:
        be = build_backend(BackendSpec.of(reg, **({"bridge": address} if address else {})))
        try:
            # models: a refit a recording kept (trial record version 2) is optimised again and checked too
            cmp = ReplayComparator.of(task_of(reg), be.h_space, exact=exact, models=True,
                                      **({"tolerance": math.inf, "worst": worst} if worst is not None else {}))
            for i, ep in enumerate(rec["episodes"]):
                logged = [log_entry(json.loads(line), version=rec["trial_record_version"]) for line in ep["lines"]]
                carried = None
                if src is not None:
                    entry = next(e for e in rec["init_from"]["episodes"] if e["episode"] == i)
                    j = int(entry["from_episode"])
                    carried = Carried(src_reg, tuple(as_records(json.loads(line)
                                                                for line in src["episodes"][j]["lines"])),
                                      f"{case['init_from']} episode {j:03d}")
                prior = None if carried is None else carried.model(be.h_space)
                new = []
                try:
                    res = train_episode(reg, be, seeds[i], replay=logged, replay_check=cmp,
                                        rerun=exact or case.get("outcomes_portable", True),
                                        prior=prior, on_trial=new.append)
                except ReplayMismatch as e:
                    raise AssertionError(f"{name}, episode {i}: {e}") from None
                if new:
                    raise AssertionError(f"{name}, episode {i}: the replayed episode goes on past the {len(logged)} "
                                         f"logged lines (its line {new[0].line()[:120]} is not in the log)")
                want = ep["summary"]
                got = res.summary()
                for key in ("status", "converged", "trials_total", "trials_by_stage", "demonstrations"):
                    if got[key] != want[key]:
                        raise AssertionError(f"{name}, episode {i}: summary {key} is {got[key]!r}, recorded "
                                             f"{want[key]!r}")
                report["trials"] += len(as_records(logged))
                if ep["evaluation"] is not None:
                    ev = evaluate_episode(reg, be, as_records(logged), episode=i, training_status=want["status"],
                                          carried=carried)
                    _compare_evaluation(name, i, ep["evaluation"], _without_time(json.loads(json.dumps(ev))),
                                        0.0 if exact else EVALUATION_RTOL, worst)
        finally:
            be.close()
    return report


#: Evaluation keys added after some cases were recorded (issue 36: unreachable conditions), and the value each
#: must have in the evaluation of a recording that predates it (nothing unreachable), given the dict it is in.
EVALUATION_ADDITIONS = {
    "n_unreachable": lambda d: 0,
    "unreachable": lambda d: [],
    "mean_error_executed": lambda d: d["mean_error"],
    "worst_error_executed": lambda d: d["worst_error"],
    "executed": lambda d: True,
}


def _compare_evaluation(name: str, episode: int, want: dict, got: dict, rtol: float, worst: dict | None) -> None:
    def walk(path, a, b):
        if isinstance(a, dict) and isinstance(b, dict):
            added = [k for k in b if k not in a and k in EVALUATION_ADDITIONS]
            for k in added:  # a recording older than the key: the key must say what the recording implies
                implied = EVALUATION_ADDITIONS[k](b)
                if b[k] != implied:
                    raise AssertionError(f"{name}, episode {episode}: evaluation {path}.{k} is {b[k]!r}, which the "
                                         f"recording (made before {k} existed) implies is {implied!r}")
            b = {k: v for k, v in b.items() if k not in added}
            if sorted(a) != sorted(b):
                raise AssertionError(f"{name}, episode {episode}: evaluation {path} has keys {sorted(b)}, "
                                     f"recorded {sorted(a)}")
            for k in a:
                walk(f"{path}.{k}" if path else k, a[k], b[k])
        elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
            for j, (x, y) in enumerate(zip(a, b)):
                walk(f"{path}[{j}]", x, y)
        elif isinstance(a, float) and isinstance(b, (int, float)) and not isinstance(b, bool):
            dev = abs(a - b) / max(1.0, abs(a))
            if worst is not None:
                key = "evaluation." + re.sub(r"\[\d+\]", "", path)
                worst[key] = max(worst.get(key, 0.0), dev)
            elif dev > rtol:
                raise AssertionError(f"{name}, episode {episode}: evaluation {path} is {b!r}, recorded {a!r} "
                                     f"(rtol {rtol:g})")
        elif a != b:
            if worst is not None and path.rsplit(".", 1)[-1] in ("success", "feasible", "in_goal", "success_rate",
                                                                "n_infeasible"):
                worst["evaluation decisions changed"] = worst.get("evaluation decisions changed", 0) + 1
                return
            raise AssertionError(f"{name}, episode {episode}: evaluation {path} is {b!r}, recorded {a!r}")

    walk("", want, got)


def main(argv: list[str]) -> int:
    import tempfile

    names = [a for a in argv if not a.startswith("--")] or list(CASES)
    if "--record" in argv:
        with tempfile.TemporaryDirectory() as tmp:
            for n in names:
                record(n, Path(tmp))
                print(f"recorded {n} in {path_of(n)}")
    else:
        for n in names:
            print(json.dumps(replay_case(n)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
