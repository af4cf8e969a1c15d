"""Recorded episodes: the trial logs that a restructuring must leave unchanged, bit for bit.

Each case is a ``kickctl train`` command line (and optionally ``kickctl evaluate``)
run in-process; its trial logs are reduced to one short hash per trial line
(sha256 of the line exactly as written, first 16 hex digits) so that a change
shows *which* trial first differs. ``python -m tests.golden.cases --record``
re-records ``tests/data/golden.json``; do that only for a deliberate, explained
change of behaviour.

Hardware trials carry the client's session-dependent trial id (``outcome.info.trial_id``);
it is removed before hashing, everything else is kept.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests" / "data" / "golden.json"
R = ROOT / "regimens"

#: name -> train args, evaluate?, the emulated cell ("bridge"), the case whose run it starts from ("init_from")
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
                                "bridge": "noisy"},
    "hardware-emulated-quiet": {"args": [R / "stand-kick.yaml", "--backend", "hardware", "--set", "budget=40"],
                                "bridge": "quiet"},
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
}


def _line_digest(line: bytes) -> str:
    rec = json.loads(line)
    info = (rec.get("outcome") or {}).get("info") or {}
    if "trial_id" in info:  # the hardware client's session id
        info.pop("trial_id")
        line = json.dumps(rec, sort_keys=True, allow_nan=False, separators=(",", ":")).encode()
    return hashlib.sha256(line).hexdigest()[:16]


def _evaluation_digest(ev: dict) -> str:
    ev = {k: v for k, v in ev.items() if k not in ("evaluated_at",)}
    return hashlib.sha256(json.dumps(ev, sort_keys=True).encode()).hexdigest()[:16]


@contextlib.contextmanager
def _bridge(kind: str | None):
    if kind is None:
        yield []
        return
    from kickctl.backends.hardware.emulator import NOISY_TRACKER, QUIET_TRACKER, EmulatedCell, PyBulletWorld

    tracker = NOISY_TRACKER if kind == "noisy" else QUIET_TRACKER
    with EmulatedCell(PyBulletWorld, tracker=tracker, seed=1) as cell:
        yield ["--bridge", cell.address]


def run_case(name: str, out: Path) -> dict:
    """Run one case into ``out``; return its digests."""
    from typer.testing import CliRunner

    from kickctl.cli import app

    case = CASES[name]
    if case.get("init_from"):  # a case that starts from another case's run: that one first
        run_case(case["init_from"], out)
    with _bridge(case.get("bridge")) as extra:
        if case.get("init_from"):
            extra = [*extra, "--init-from", str(out / case["init_from"])]
        args = ["train", *map(str, case["args"]), *extra, "--out", str(out), "--name", name, "--no-figures"]
        res = CliRunner().invoke(app, args)
        if res.exit_code != 0:
            raise AssertionError(f"{name}: kickctl {' '.join(args)} exited {res.exit_code}: {res.output}")
        run = out / name
        episodes = sorted((run / "episodes").iterdir())
        result = {"episodes": []}
        for ep in episodes:
            lines = (ep / "trials.jsonl").read_bytes().splitlines()
            result["episodes"].append([_line_digest(line) for line in lines])
        if case.get("evaluate"):
            res = CliRunner().invoke(app, ["evaluate", str(run), "--json"])
            if res.exit_code != 0:
                raise AssertionError(f"{name}: evaluate exited {res.exit_code}: {res.output}")
            result["evaluations"] = [_evaluation_digest(json.loads((ep / "evaluation.json").read_text()))
                                     for ep in episodes]
    return result


def main(argv: list[str]) -> int:
    import tempfile

    names = [a for a in argv if not a.startswith("--")] or list(CASES)
    with tempfile.TemporaryDirectory() as tmp:
        got = {n: run_case(n, Path(tmp)) for n in names}
    if "--record" in argv:
        old = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {}
        old.update(got)
        GOLDEN.write_text(json.dumps(old, indent=1) + "\n")
        print(f"recorded {', '.join(names)} in {GOLDEN}")
    else:
        print(json.dumps({n: {"episodes": [len(e) for e in g["episodes"]]} for n, g in got.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
