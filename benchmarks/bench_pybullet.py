"""Speed of the PyBullet backend: trials per second on one core, ms per rendered frame.

Run by hand: ``python benchmarks/bench_pybullet.py [--n 200]``. Prints a table of
medians over repeated batches, and ratios against a baseline measured in the
same run: the fully stepped reference (``fast=False``), so the table also shows
what the closed-form roll-in and the RK4 flight buy. The machine is shared, so
read the medians and the ratios, not single numbers.

Kicks are drawn uniformly from each task's h box (rolling x0 from its ranges),
the mix the learner produces around its demonstrations and beyond.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import numpy as np

from kickctl.backends.pybullet import PyBulletBackend
from kickctl.tasks import ROLLING, STAND


def _kicks(b, n, rng):
    hs = b.h_space
    out = []
    for _ in range(n):
        h = hs.low + rng.random(hs.dim) * (hs.high - hs.low)
        x0 = () if b.task is STAND else (rng.uniform(1.0, 4.0), rng.uniform(-np.pi / 4, np.pi / 4))
        out.append((x0, h))
    return out


def _rate(b, kicks, batches):
    rates = []
    per = max(1, len(kicks) // batches)
    for i in range(batches):
        chunk = kicks[i * per:(i + 1) * per]
        t = time.perf_counter()
        for x0, h in chunk:
            b.trial(x0, h)
        rates.append(len(chunk) / (time.perf_counter() - t))
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="kicks per task (fast path)")
    ap.add_argument("--batches", type=int, default=5)
    ap.add_argument("--frames", type=int, default=20)
    args = ap.parse_args()
    rng = np.random.default_rng(2024)
    rows = []
    for task, goal in ((STAND, 20.0), (ROLLING, 10.0)):
        fast, ref = PyBulletBackend(task), PyBulletBackend(task, fast=False)
        kicks = _kicks(fast, args.n, rng)
        feas = sum(fast.trial(x0, h).feasible for x0, h in kicks[:50])
        r_fast = _rate(fast, kicks, args.batches)
        r_ref = _rate(ref, kicks[: max(args.batches, args.n // 4)], args.batches)
        rows.append((task.name, r_fast, r_ref, goal, feas))
        fast.close()
        ref.close()
    print(f"{'task':8} {'fast trials/s':>14} {'stepped trials/s':>17} {'ratio':>6} {'goal':>5} "
          f"{'feasible':>9}")
    for name, rf, rr, goal, feas in rows:
        print(f"{name:8} {rf:14.1f} {rr:17.1f} {rf / rr:6.1f} {goal:5.0f} {feas:6d}/50")
    # rendering
    with PyBulletBackend(STAND) as b, tempfile.TemporaryDirectory() as tmp:
        for w, h in ((320, 240), (160, 120)):
            times = []
            for _ in range(3):
                t = time.perf_counter()
                paths = b.render((), b.h_space.nominal, os.path.join(tmp, "k.gif"),
                                 frames_dir=os.path.join(tmp, "f"), width=w, height=h, fps=25)
                times.append((time.perf_counter() - t) / (len(paths) - 1))
            print(f"render {w}x{h}: {1000 * statistics.median(times):.1f} ms per frame "
                  f"(median of 3 kicks, {len(paths) - 1} frames each, trial included)")


if __name__ == "__main__":
    main()
