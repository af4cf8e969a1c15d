"""The two peers of issue 21 (BoTorch, GPREPS) against the GP forward model: compute per trial, and a small
head-to-head on the analytic backend.

    python benchmarks/bench_peers_compute.py                        # compute per trial (a few minutes)
    python benchmarks/bench_peers_compute.py --head-to-head --seed 3100 --episodes 4 --jobs 2 --out /tmp/h2h

**Compute.** One data stream for all three: the trials of one analytic episode of
``regimens/one-stage-gp.yaml`` (the rolling task's default, root seed ``--seed``, its tolerance cut to
1 cm so that it runs its whole ``--budget``), fed one at a time
(``TrainedModel.extend``), each followed by the learner's answer for the next trial's goal (the
GP forward model's solve, BoTorch's acquisition optimisation, GPREPS's policy draw): the learning
time of that trial. For GPREPS the stream's trials after the demonstrations are its rollouts, so each
refits the model and runs its policy updates on artificial rollouts (the regimen's options). Printed:
the median over ``--repeats`` passes of the median process time per trial of the trials whose memory
is within 20 % of N, and its ratio to the GP forward model's, measured in the same run.

**Head-to-head.** ``kickctl sweep`` of each task's default regimen (GP forward) and its BoTorch and
GPREPS regimens on the analytic backend, ``--episodes`` episodes each on root seed ``--seed`` (one not
used for tuning: docs/peers-tuning.md), then ``kickctl compare-runs`` of the sweep; the commands are
printed as they run. Preliminary evidence, not docs/peers.md (which runs the report's seeds and budgets).
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SIZES = (10, 25, 50, 100)
#: the head-to-head: per task, the regimens (GP forward, BoTorch, GPREPS) and the sets that fit the analytic backend
TASKS = {
    "rolling-1": ["regimens/one-stage-gp.yaml", "regimens/one-stage-botorch.yaml", "regimens/one-stage-gpreps.yaml"],
    "stand-noisy": ["regimens/stand-kick-noisy-gp.yaml", "regimens/stand-kick-noisy-botorch.yaml",
                    "regimens/stand-kick-noisy-gpreps.yaml"],
}
#: the stand regimens' explicit demonstrations are PyBullet kicks (on the analytic backend: its own), and
#: their noise is PyBullet's tracker's (on the analytic backend: its measurement noise, 1 cm)
ANALYTIC_SETS = {"stand-noisy": ["demonstrations={source: backend}", "backend_options={noise: 0.01}"]}


def stream(seed: int, budget: int):
    from kickctl.backends import make_backend
    from kickctl.regimen import load_regimen
    from kickctl.tasks import task_of
    from kickctl.training.episode import train_episode

    # a tolerance the episode does not reach within the budget: the stream is ``budget`` trials long
    reg = load_regimen(ROOT / "regimens/one-stage-gp.yaml", ["backend=analytic", f"budget={budget}",
                                                             "stages.0.tolerance=0.01"])
    backend = make_backend("analytic", task_of(reg))
    recs = []
    train_episode(reg, backend, np.random.SeedSequence(seed), on_trial=recs.append)
    return backend, recs


def per_trial(path: str, sets: list[str], backend, records, *, rollouts: bool) -> dict[int, float]:
    """Process time (s) of each trial's learning, keyed by the memory size after it."""
    from kickctl.learning.model import TrainedModel
    from kickctl.regimen import load_regimen
    from kickctl.tasks import task_of

    reg = load_regimen(ROOT / path, ["backend=analytic", *sets])
    task = task_of(reg)
    model = TrainedModel(reg, task, backend.h_space)
    learner = model.stack.learners[0]
    rng = np.random.default_rng(0)
    out = {}
    for rec, nxt in zip(records, records[1:]):
        if rollouts and rec.kind != "demo":
            rec = dataclasses.replace(rec, kind="rollout")
        t = time.process_time()
        model.extend([rec])
        if nxt.kind != "demo":
            u = model.plans[0].input_of(nxt.x0, nxt.xf_target)
            if hasattr(learner, "sample"):
                learner.sample(u, rng)
            else:
                model.stack.stage_output(0, nxt.x0, nxt.xf_target)
        out[len(model.stack.memories[0])] = time.process_time() - t
    return out


def compute(args) -> None:
    backend, records = stream(args.seed, args.budget)
    print(f"data stream: {len(records)} trials of one analytic episode of regimens/one-stage-gp.yaml "
          f"(root seed {args.seed}); process time per trial's learning, median of {args.repeats} passes")
    cells = [("gp-forward", "regimens/one-stage-gp.yaml", [], False),
             ("botorch", "regimens/one-stage-botorch.yaml", [], False),
             ("gpreps", "regimens/one-stage-gpreps.yaml", [], True)]
    table = {}
    for name, path, sets, roll in cells:
        passes = [per_trial(path, sets, backend, records, rollouts=roll) for _ in range(args.repeats)]
        row = {}
        for n in SIZES:
            meds = [np.median([v for k, v in p.items() if 0.8 * n <= k <= 1.2 * n] or [np.nan]) for p in passes]
            row[n] = float(np.median(meds))
        table[name] = row
    print("| learner | " + " | ".join(f"N = {n}" for n in SIZES) + " |")
    print("|---|" + "---|" * len(SIZES))
    for name, row in table.items():
        cells_txt = []
        for n in SIZES:
            ms = row[n] * 1e3
            ratio = row[n] / table["gp-forward"][n]
            cells_txt.append(f"{ms:.3g} ms" + ("" if name == "gp-forward" else f" ({ratio:.2g}x)"))
        print(f"| {name} | " + " | ".join(cells_txt) + " |")


def run(cmd: list[str]) -> None:
    print("$ " + " ".join(shlex.quote(c) for c in cmd), flush=True)
    subprocess.run(cmd, check=True, cwd=ROOT)


def head_to_head(args) -> None:
    out = Path(args.out)
    for key, regimens in TASKS.items():
        name = f"h2h-{key}"
        if not (out / name).exists():
            sets = sum((["--set", s] for s in [f"budget={args.h2h_budget}", *ANALYTIC_SETS.get(key, [])]), [])
            run(["kickctl", "sweep", *regimens, "--backend", "analytic", *sets, "--episodes", str(args.episodes),
                 "--seed", str(args.seed), "--jobs", str(args.jobs), "--out", str(out), "--name", name])
        run(["kickctl", "compare-runs", str(out / name)])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3100, help="root seed (not one used for tuning)")
    ap.add_argument("--budget", type=int, default=120, help="trials of the compute data stream")
    ap.add_argument("--repeats", type=int, default=3, help="passes over the stream (the median is printed)")
    ap.add_argument("--head-to-head", action="store_true", help="also run the sweeps and compare them")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--h2h-budget", type=int, default=200, help="episode budget of the head-to-head")
    ap.add_argument("--out", default="runs/peers-h2h")
    ap.add_argument("--no-compute", action="store_true", help="only the head-to-head")
    args = ap.parse_args(argv)
    if not args.no_compute:
        compute(args)
    if args.head_to_head:
        head_to_head(args)


if __name__ == "__main__":
    sys.exit(main())
