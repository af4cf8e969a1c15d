"""Benchmark: ``kickctl evaluate`` and training of a 250-trial episode, the GP default against LWR.

Run by hand (not part of the test suite)::

    .venv/bin/python benchmarks/bench_evaluate.py               # 5 repeats each; a few minutes
    .venv/bin/python benchmarks/bench_evaluate.py --repeats 3
    .venv/bin/python benchmarks/bench_evaluate.py --parts        # where the GP episode's time goes; a minute

Setting: one episode of ``regimens/one-stage-gp.yaml`` (the rolling task's default, the GP forward
model) and one of ``regimens/one-stage-improved.yaml`` (LWR), both on the analytic backend, seed 5,
``budget=250`` and ``stages.0.prowess=1000`` so that each runs its whole budget of 250 trials.
Every figure is a whole process (``python -m kickctl.cli ...``, start-up and imports included) timed
by wall clock, the median of ``--repeats``, GP and LWR alternated so that both see the same load:

* ``train``: ``kickctl train`` of the episode, and ``episode``, its ``summary.json`` wall time (the
  episode alone, as the issue's target counts it);
* ``evaluate``: ``kickctl evaluate RUN`` (50 kicks, the figure drawn), the model rebuilt from the log
  with the hyper-parameters it kept (trial record version 2);
* ``evaluate, v1 log``: the same on a copy of the GP run's log without the kept refits (as a run
  logged before version 2 is), which optimises them again: what the kept model saves.

``--parts`` times, in one process, what the GP episode spends in the hyper-parameter optimisations of its refits
(every ``optimise_lml`` call) and in its solves (every ``GPForward.solve_many`` call), each episode after a
first one (which also pays numba's cache load) with the refit cache emptied, against LWR's whole episode in
the same process: the optimisations and the solves are the logged decisions' own arithmetic, so their sum over
LWR's episode is a floor under the ratio that no other cut of the episode can go below. Measured on 2026-12-25
(load average 0.5, medians of 3 and of 5): LWR's episode 0.52 and 0.54 s; the GP's 3.07 and 3.15 s (5.9 and 5.8
times), of which the optimisations 1.38 and 1.48 s and the solves 0.81 and 0.80 s: a floor of 4.2 times in both,
over the target of 3.

Issue 36's targets: evaluate at most 1.5 times LWR's, the episode at most 3 times LWR's. The machine
may be shared: the table says the load average, and the ratios (measured in one session) are what
to compare.

Measured on 2026-12-24 (2 shared cores, load average 5.4; 5 repeats): evaluate 7.5 s against LWR's
5.6 s (1.34 times; before the model was kept and scikit-learn left the GP's start-up, 3.4 times in
the same session's check, and the v1 log row, 2.1 times, is the optimisation alone); the episode
9.3 s against 2.4 s (3.95 times), whole ``kickctl train`` 2.2 times. Again after the feasibility
check landed (3 repeats, load 5.0): evaluate 1.49 times, the v1 log 2.31, the episode 4.48, train
2.68. What GP evaluation still pays beyond LWR's is numba's import and cache load (about 0.7 s). What the episode's time is
(cProfile): the hyper-parameter optimisations at the refit sizes (about half: LAPACK in the
likelihood, L-BFGS-B and the Newton polish), the solves (a quarter) and numba's start-up (about
1 s); each of the first two is the logged decisions' own arithmetic, not cut here.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OVERRIDES = ["budget=250", "stages.0.prowess=1000"]
SETS = ["--backend", "analytic", "--seed", "5"] + [a for o in OVERRIDES for a in ("--set", o)]
REGIMENS = {"gp": ROOT / "regimens" / "one-stage-gp.yaml", "lwr": ROOT / "regimens" / "one-stage-improved.yaml"}
TARGETS = {"evaluate": 1.5, "episode": 3.0}


def kickctl(*args) -> float:
    """Run ``kickctl *args`` in a fresh process; its wall time (s)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "kickctl.cli", *map(str, args)], cwd=ROOT, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": str(ROOT)})
    return time.perf_counter() - t0


def without_refits(run: Path, to: Path) -> Path:
    """A copy of ``run`` whose log has no kept refits and says version 1 (a run from before version 2)."""
    from kickctl.runs import Run

    shutil.copytree(run, to)
    old = Run.open(to)
    for i in range(old.episodes()):
        old.trials_path(i).write_text("".join(dataclasses.replace(r, model=None).line() + "\n"
                                              for r in old.trials(i)))
    old.update_info(trial_record_version=1)
    return to


def parts(repeats: int) -> None:
    """``--parts``: the GP episode's refit optimisations and solves against LWR's episode, in this process."""
    import functools

    from kickctl.api.training import train
    from kickctl.learning.gp import _scheduled, forward
    from kickctl.learning.gp.likelihood import REFITS

    spent = {"optimisations": 0.0, "solves": 0.0}

    def timed(owner, name, key):
        inner = getattr(owner, name)

        @functools.wraps(inner)
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return inner(*a, **k)
            finally:
                spent[key] += time.perf_counter() - t0
        setattr(owner, name, wrapper)

    timed(_scheduled, "optimise_lml", "optimisations")
    timed(forward.GPForward, "solve_many", "solves")
    rows: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats + 1):
            for name, regimen in REGIMENS.items():
                REFITS.clear()
                spent.update(optimisations=0.0, solves=0.0)
                train(regimen, backend="analytic", seed=5, sets=OVERRIDES, out=tmp, name=f"{name}-{r}")
                summary = json.loads((Path(tmp) / f"{name}-{r}" / "episodes" / "000" / "summary.json").read_text())
                if r == 0:
                    continue  # numba's cache load and the imports
                rows.setdefault(f"{name} episode", []).append(summary["wall_time"])
                if name == "gp":
                    for key, value in spent.items():
                        rows.setdefault(f"gp {key}", []).append(value)
    med = {k: statistics.median(v) for k, v in rows.items()}
    lwr = med["lwr episode"]
    print(f"250-trial episodes, analytic backend, seed 5, in one process after a first of each; median of {repeats} "
          f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)\n")
    print(f"{'what':<44} {'s':>7} {'/ LWR episode':>14}")
    for label, value in (("LWR episode", lwr), ("GP episode", med["gp episode"]),
                         ("  of which the refits' optimisations", med["gp optimisations"]),
                         ("  of which the solves", med["gp solves"]),
                         ("  optimisations + solves (the floor)", med["gp optimisations"] + med["gp solves"])):
        print(f"{label:<44} {value:7.2f} {value / lwr:14.2f}")
    print(f"\ntarget: the GP episode at most {TARGETS['episode']:.1f} times LWR's")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--parts", action="store_true", help="where the GP episode's time goes (in one process)")
    args = ap.parse_args(argv)
    if args.parts:
        parts(args.repeats)
        return 0
    times: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for r in range(args.repeats):
            for name, regimen in REGIMENS.items():
                run = out / f"{name}-{r}"
                times.setdefault(f"train {name}", []).append(kickctl("train", regimen, *SETS, "--out", out,
                                                                     "--name", run.name, "--no-figures"))
                summary = json.loads((run / "episodes" / "000" / "summary.json").read_text())
                assert summary["trials_total"] == 250, summary["trials_total"]
                times.setdefault(f"episode {name}", []).append(summary["wall_time"])
        for r in range(args.repeats):
            for name in REGIMENS:
                times.setdefault(f"evaluate {name}", []).append(kickctl("evaluate", out / f"{name}-0"))
            old = without_refits(out / "gp-0", out / f"gp-v1-{r}")
            times.setdefault("evaluate gp, v1 log", []).append(kickctl("evaluate", old))
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"250-trial episodes, analytic backend, seed 5; median of {args.repeats} whole processes "
          f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)\n")
    print(f"{'what':<22} {'GP (s)':>8} {'LWR (s)':>8} {'GP / LWR':>9} {'target':>7}")
    for what in ("train", "episode", "evaluate"):
        ratio = med[f"{what} gp"] / med[f"{what} lwr"]
        target = f"{TARGETS[what]:.1f}" if what in TARGETS else ""
        print(f"{what:<22} {med[f'{what} gp']:8.2f} {med[f'{what} lwr']:8.2f} {ratio:9.2f} {target:>7}")
    v1 = med["evaluate gp, v1 log"]
    print(f"{'evaluate, v1 log':<22} {v1:8.2f} {med['evaluate lwr']:8.2f} {v1 / med['evaluate lwr']:9.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
