"""Benchmark: the GP forward model's per-trial cost, compiled and in numpy, and its sweeps against LWR.

Run by hand (not part of the test suite)::

    python benchmarks/bench_gp_forward.py                      # everything, 20-episode PyBullet sweeps
    python benchmarks/bench_gp_forward.py --episodes 2         # a quick run: 2-episode sweeps
    python benchmarks/bench_gp_forward.py --no-sweep           # learning, evaluation and anytime only

The model is :mod:`kickctl.learning.gp`: the Cholesky factor grown by one row
per trial, all starts advanced together by projected Newton with analytic
gradients and Hessians, all evaluation conditions in one batched solve, the
hyper-parameters optimised at the refit sizes by the hand-written likelihood
with its analytic gradient for all outputs of a GP in one pass, warm-started
from the previous optimum plus the initial kernel, at most 200 points, each end
point polished by Newton. Its refits are shown apart (``refit``: one
optimisation as the live learner runs it, amortised over the refit interval at
N, ``N * (growth - 1)``), and in the total.

Its solve and likelihood run compiled (:mod:`kickctl.learning.gp.compiled`,
:mod:`kickctl.learning.gp.compiled_likelihood`, numba); the ``numpy`` column is
the same model with both in numpy and scipy (``forward.COMPILED_SOLVE = False``,
``likelihood._neg_lml_numpy``). The two columns make the same decisions to
rounding.

Until its retirement this script also timed the model before issue 19 in the
same run (``benchmarks/gp_baseline.py``); the figures README.md quotes for it
were measured with the script and the baseline at git tag
``gp-baseline-retired``.

Rows:

* ``learn N`` -- per trial at memory size N, on rolling-task data from the
  analytic backend (x0 and h drawn in their ranges, kicked): ``post`` adding
  the N-th experience to the posterior, ``solve`` the h for a goal (starts 4,
  variance weight 10, as ``one-stage-gp.yaml``), ``refit`` one hyper-parameter
  optimisation at N amortised, ``total`` their sum. Medians over repeats.
* ``evaluate`` -- one evaluation of a rolling model (50 conditions, analytic
  backend): rebuild from the log plus 50 kicks; the log is an analytic episode
  of ``one-stage-gp.yaml`` (extended to a long budget so that N is large).
* ``anytime`` -- the model after its first t trials at 6 checkpoints, each evaluated.
* ``sweep`` -- wall time of ``kickctl sweep`` of the rolling default on
  PyBullet (``--episodes``, evaluated), the GP vs the same regimen with LWR
  (``one-stage-improved.yaml``).
* ``--what-if`` -- not the model as it runs: its solve with fewer proximal
  rounds (``forward.PROXIMAL_ROUNDS``) or starts than the tuned 2 rounds and 4
  starts, on the same models and goals, beside the post and refit times of its
  ``learn N`` row: what the per-trial time would be with the cheaper solves
  that change the decisions (issue 19's closing note).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

import kickctl.evaluation as evaluation  # noqa: E402
import kickctl.learning.gp as gp  # noqa: E402
from kickctl.backends import make_backend  # noqa: E402
from kickctl.learning.gp import forward, likelihood  # noqa: E402
from kickctl.learning.params import GPParams  # noqa: E402
from kickctl.regimen import load_regimen  # noqa: E402
from kickctl.tasks import task_of  # noqa: E402
from kickctl.training.episode import train_episode  # noqa: E402

STARTS, WEIGHT = 4, 10.0  # one-stage-gp.yaml's learner


class NumpyKernels:
    """Context: the model with its solve and likelihood in numpy and scipy (the references)."""

    def __enter__(self):
        self.saved = forward.COMPILED_SOLVE, likelihood._neg_lml
        forward.COMPILED_SOLVE, likelihood._neg_lml = False, likelihood._neg_lml_numpy

    def __exit__(self, *exc):
        forward.COMPILED_SOLVE, likelihood._neg_lml = self.saved


def rolling_data(n: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n feasible analytic kicks of the rolling task, normalised as the learner does."""
    regimen = load_regimen(ROOT / "regimens" / "one-stage-gp.yaml")
    task = task_of(regimen)
    backend = make_backend("analytic", task)
    hs = backend.h_space
    low, high = np.asarray(hs.low, float), np.asarray(hs.high, float)
    x0lo, x0hi = np.array([c.low for c in task.x0]), np.array([c.high for c in task.x0])
    iy, iz = task.xf_index(("y", "z"))
    X0, H, XF = [], [], []
    while len(H) < n:
        x0, h = rng.uniform(x0lo, x0hi), rng.uniform(low, high)
        out = backend.trial(x0, h, np.random.default_rng(len(H)))
        if out.feasible and np.all(np.isfinite(out.xf[[iy, iz]])):
            X0.append((x0 - x0lo) / (x0hi - x0lo))
            H.append((h - low) / (high - low))
            XF.append(out.xf[[iy, iz]])
    return np.array(X0), np.array(H), np.array(XF)


def ms(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return (time.perf_counter() - t0) * 1e3


def refit_ms(seed: int, n: int, data) -> float:
    """One hyper-parameter optimisation at the refit size s <= n, as the live learner runs it: warm-started
    from the optimum at the refit size before s, so that one is computed first (untimed, in a cache of the
    model's own, so that nothing is found cached)."""
    X0, H, XF = data
    s = gp.last_refit_size(n)
    model = gp.GPForward(seed=seed, cache=likelihood.RefitCache())
    sizes = gp.refit_sizes(s)
    if len(sizes) > 1:
        model.fit(X0[:sizes[-2]], H[:sizes[-2]], XF[:sizes[-2]])
    return ms(lambda: model.fit(X0[:s], H[:s], XF[:s]))


def learn_row(n: int, data, repeats: int, rng_seed: int) -> dict:
    X0, H, XF = data
    posts, solves, refits = [], [], []
    for r in range(repeats):
        model = gp.GPForward(seed=r)
        for m in range(max(1, n - 3), n):  # the live state at n - 1: fitted step by step near n
            model.fit(X0[:m], H[:m], XF[:m])
        posts.append(ms(lambda: model.fit(X0[:n], H[:n], XF[:n])))
        goal_rng = np.random.default_rng([rng_seed, r])
        j = goal_rng.integers(n)
        solves.append(ms(lambda: model.solve(X0[j], XF[j] + 0.1 * goal_rng.normal(size=2), np.zeros(4), np.ones(4),
                                             starts=STARTS, variance_weight=WEIGHT, rng=goal_rng)))
        refits.append(refit_ms(r, n, data))
    interval = max(1.0, n * (GPParams().refit_growth - 1))
    row = {"post": np.median(posts), "solve": np.median(solves), "refit": np.median(refits) / interval}
    row["total"] = row["post"] + row["solve"] + row["refit"]
    return row


#: (proximal rounds, starts) of the --what-if solves; the first is the model as it runs
WHAT_IF = ((2, 4), (1, 4), (2, 2), (1, 2), (1, 1))


def what_if_solves(n: int, data, repeats: int, rng_seed: int) -> list[float]:
    """Median solve time (ms) at memory size n for each of :data:`WHAT_IF`, on the models and goals of
    :func:`learn_row`'s new rows."""
    X0, H, XF = data
    times = [[] for _ in WHAT_IF]
    saved = forward.PROXIMAL_ROUNDS
    try:
        for r in range(repeats):
            model = gp.GPForward(seed=r)
            model.fit(X0[:n], H[:n], XF[:n])
            # untimed: the first solve after a fit from scratch (its refit chain has just evicted the factors
            # from cache) took twice the time of the learn row's, which follows a one-row update
            model.solve(X0[0], XF[0], np.zeros(4), np.ones(4), starts=STARTS, variance_weight=WEIGHT,
                        rng=np.random.default_rng(0))
            for k, (rounds, starts) in enumerate(WHAT_IF):
                goal_rng = np.random.default_rng([rng_seed, r])
                j = goal_rng.integers(n)
                target = XF[j] + 0.1 * goal_rng.normal(size=2)
                forward.PROXIMAL_ROUNDS = rounds
                times[k].append(ms(lambda: model.solve(X0[j], target, np.zeros(4), np.ones(4), starts=starts,
                                                       variance_weight=WEIGHT, rng=goal_rng)))
    finally:
        forward.PROXIMAL_ROUNDS = saved
    return [float(np.median(t)) for t in times]


def episode_records(budget: int, seed: int) -> tuple:
    # a tight tolerance keeps it learning to the budget
    regimen = load_regimen(ROOT / "regimens" / "one-stage-gp.yaml", [f"budget={budget}", "stages.0.tolerance=0.002"])
    backend = make_backend("analytic", task_of(regimen))
    records = []
    train_episode(regimen, backend, np.random.SeedSequence(seed), on_trial=records.append)
    return regimen, backend, records


def sweep_seconds(regimen: str, episodes: int, out: Path) -> float:
    args = [sys.executable, "-m", "kickctl.cli", "sweep", str(ROOT / "regimens" / regimen), "--episodes", str(episodes),
            "--jobs", "1", "--out", str(out), "--seed", "4242"]
    t0 = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--sizes", default="25,100,400")
    ap.add_argument("--eval-repeats", type=int, default=3)
    ap.add_argument("--budget", type=int, default=250, help="trials of the analytic episode evaluated")
    ap.add_argument("--episodes", type=int, default=20, help="episodes of each sweep")
    ap.add_argument("--no-sweep", action="store_true")
    ap.add_argument("--what-if", action="store_true", help="also time cheaper solves (fewer rounds or starts)")
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_gp_forward"))
    a = ap.parse_args()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    sizes = [int(s) for s in a.sizes.split(",")]
    data = rolling_data(max(sizes), np.random.default_rng(0))
    print(f"{'row':<14}{'numpy ms':>10}{'new ms':>10}{'numpy/new':>10}"
          "   post / solve / refit amortised (ms): new; numpy")
    learn_row(sizes[0], data, 1, 0)  # untimed: the first compiled calls load numba's cache from disk
    rows = {}
    for n in sizes:
        with NumpyKernels():
            lib = learn_row(n, data, a.repeats, n)
        new = rows[n] = learn_row(n, data, a.repeats, n)
        parts = "; ".join(f"{r['post']:.2f} / {r['solve']:.2f} / {r['refit']:.2f}" for r in (new, lib))
        print(f"{'learn ' + str(n):<14}{lib['total']:>10.2f}{new['total']:>10.2f}"
              f"{lib['total'] / new['total']:>10.1f}   {parts}", flush=True)

    if a.what_if:
        print("what if (new model; ms): solve with (rounds, starts), and post + solve + refit amortised")
        print(f"{'N':<8}" + "".join(f"{str(v):>18}" for v in WHAT_IF))
        for n in sizes:
            solves, r = what_if_solves(n, data, a.repeats, n), rows[n]
            print(f"{n:<8}" + "".join(f"{t:>8.2f} /{r['post'] + t + r['refit']:>8.2f}" for t in solves), flush=True)

    regimen, backend, records = episode_records(a.budget, 7)
    n_rec = len(records)

    def evaluate():
        evaluation.evaluate_episode(regimen, backend, records, episode=0)

    at = sorted({max(1, round(n_rec * f)) for f in (0.1, 0.2, 0.35, 0.5, 0.75, 1.0)})

    def anytime():
        evaluation.evaluate_curve(regimen, backend, records, at, episode=0)

    for name, fn in ((f"evaluate ({n_rec} tr)", evaluate), (f"anytime x{len(at)}", anytime)):
        new = np.median([ms(fn) for _ in range(a.eval_repeats)])
        with NumpyKernels():
            lib = np.median([ms(fn) for _ in range(a.eval_repeats)])
        print(f"{name:<14}{lib:>10.0f}{new:>10.0f}{lib / new:>10.1f}", flush=True)

    if not a.no_sweep:
        a.out.mkdir(parents=True, exist_ok=True)
        lwr = sweep_seconds("one-stage-improved.yaml", a.episodes, a.out)
        fast = sweep_seconds("one-stage-gp.yaml", a.episodes, a.out)
        print(f"sweep x{a.episodes} (s): LWR {lwr:.1f}, GP {fast:.1f} ({fast / lwr:.2f}x LWR)")


if __name__ == "__main__":
    main()
