"""Benchmark: anytime evaluation of a 400-trial episode at 6 checkpoints (target: under 10 s).

Run by hand (not part of the test suite)::

    .venv/bin/python benchmarks/bench_anytime.py              # LWR, GP inverse, GP forward; about 12 minutes
    .venv/bin/python benchmarks/bench_anytime.py --only lwr   # the default learner alone

Setting: one episode of ``regimens/one-stage-improved.yaml`` on PyBullet (the
rolling task in one 4-D stage, 50 evaluation kicks per checkpoint) with
``prowess`` raised so that it runs its whole budget of 400 trials, trained once
per learner (not timed); each GP learner with the options of the peers report
(gp-forward's make it ``regimens/one-stage-gp.yaml``, the task's default). Timed, wall clock, median of ``--repeats`` runs:

* ``curve``: :func:`kickctl.evaluation.evaluate_curve` at t = 10, 25, 50, 100,
  200, 400 (the model rebuilt after each t in one pass over the log, each
  evaluated); what ``kickctl evaluate RUN --at 10,25,50,100,200,400`` does per episode;
* ``final``: :func:`kickctl.evaluation.evaluate_episode`, the one evaluation of
  the final model (the baseline, measured in the same run);
* ``rebuild each t``: the same six points with the model rebuilt from scratch
  for each t (:func:`kickctl.evaluation.rebuild_model` with ``trials=t``), the
  approach ``curve`` avoids (a GP model then optimises its hyper-parameters at
  every refit size up to t, for every t).

The machine may be shared: the table says how many cores were busy.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
AT = (10, 25, 50, 100, 200, 400)
#: Each learner with the options the peers report runs on this task (kickctl.studies.peers.TUNED,
#: "rolling-1"); gp-forward's are those of regimens/one-stage-gp.yaml, the task's default.
LEARNERS = {"lwr": None, "gp-inverse": "{kind: gp-inverse, outputs: shared}",
            "gp-forward": "{kind: gp-forward, starts: 4, variance_weight: 1.0}"}
TARGET_S = 10.0


def episode(learner: str | None, seed: int):
    """Train one 400-trial episode; its regimen, backend and records."""
    from kickctl.backends import make_backend
    from kickctl.record import read_back
    from kickctl.regimen import load_regimen
    from kickctl.training.episode import train_episode

    sets = ["budget=400", "stages.0.prowess=1000"] + ([f"learner={learner}"] if learner else [])
    reg = load_regimen(ROOT / "regimens/one-stage-improved.yaml", sets)
    be = make_backend(reg.backend, reg.task, **reg.backend_options)
    records = []
    train_episode(reg, be, np.random.SeedSequence(seed), on_trial=records.append)
    return reg, be, read_back(records)  # as read back from trials.jsonl


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    from kickctl.evaluation import evaluate_curve, evaluate_episode, evaluate_model, rebuild_model
    from kickctl.tasks import task_of

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="*", default=list(LEARNERS), choices=list(LEARNERS))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=11)
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    rows = []
    for key in args.only:
        print(f"training a 400-trial {key} episode ...", file=sys.stderr, flush=True)
        reg, be, records = episode(LEARNERS[key], args.seed)
        task = task_of(reg)
        try:
            def curve():
                evaluate_curve(reg, be, records, AT, episode=0)

            def final():
                evaluate_episode(reg, be, records, episode=0)

            def each():
                for t in AT:
                    evaluate_model(rebuild_model(reg, task, be.h_space, records, trials=t), be)

            times = {name: statistics.median(timed(fn) for _ in range(args.repeats))
                     for name, fn in (("curve", curve), ("final", final), ("each", each))}
        finally:
            be.close()
        rows.append((key, len(records), times))
    print(f"Anytime evaluation of one 400-trial episode at t = {', '.join(map(str, AT))}: wall seconds, median of "
          f"{args.repeats} (load average {load:.1f} on {os.cpu_count()} cores when started)")
    print(f"{'learner':<11} {'trials':>6} {'curve (s)':>10} {'final (s)':>10} {'curve/final':>12} "
          f"{'rebuild each t (s)':>19} {'target < 10 s':>14}")
    for key, n, t in rows:
        print(f"{key:<11} {n:>6} {t['curve']:>10.2f} {t['final']:>10.2f} {t['curve'] / t['final']:>12.1f} "
              f"{t['each']:>19.2f} {'met' if t['curve'] < TARGET_S else 'not met':>14}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
