"""Executors against each other: episodes per second, overhead per episode, and a cluster projection.

Trains the same stand-task episodes (``regimens/stand-kick.yaml`` on PyBullet, or
``--regimen``) with each executor -- in this process (the baseline), the local
pool and Ray, with 1 and 2 workers -- as sweeps of one cell through
:mod:`kickctl.sweeps`, and prints a table (run by hand, not a test)::

    python benchmarks/bench_sweep.py                      # 8 episodes, 3 repeats
    python benchmarks/bench_sweep.py --episodes 16 --repeats 5

Every configuration trains the same episodes (same seeds), so their trials are
the same and only the executor differs. Each configuration trains N and then
2N episodes; the difference removes what is paid once per sweep (worker
start-up, each worker building its backend), which is reported apart as
start-up. With ``w`` workers the executor's overhead per episode is the worker
time it spends per additional episode beyond training itself (transport,
scheduling, writing the logs): ``(wall(2N) - wall(N)) * w / N`` minus the
in-process cost of those episodes. It is quoted as a ratio to the in-process
cost per episode, both measured in the same repeat; figures are medians over
repeats. Run it on an otherwise idle machine: with ``w`` = 2 on 2 cores any
other load shows up as overhead. Ray's instance start-up is measured apart (it
is paid once per sweep). The projection for N nodes of ``--cores`` cores
assumes the measured per-episode cost and overhead and no other contention.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _sweep_once(regimen: Path, episodes: int, seed: int, executor, out: Path, name: str) -> float:
    """Wall time (s) of training one cell's episodes with ``executor`` (no evaluation)."""
    from kickctl import sweeps as sw

    cells = sw.plan_cells([str(regimen)], [])
    resolved = sw.resolve_cells(cells, [], seed, None)
    backends = sw.backends_for(resolved)
    try:
        sweep, runs = sw.create_sweep(out, name, cells, resolved, sets=[], seed=seed, episodes=episodes,
                                      backend=None, grid=[], executor=executor.name, jobs=executor.workers,
                                      backends=backends)
    finally:
        for b in backends.values():
            b.close()
    t0 = time.perf_counter()
    res = sw.run_sweep(sweep, runs, executor=executor, evaluate=False, fsync=True)
    wall = time.perf_counter() - t0
    if res.status != "completed":
        raise SystemExit(f"{name}: the sweep ended {res.status}")
    return wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--regimen", type=Path, default=ROOT / "regimens" / "stand-kick.yaml")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cores", type=int, default=2, help="cores per node, for the projection")
    ap.add_argument("--no-ray", action="store_true")
    args = ap.parse_args(argv)

    from kickctl.executors import InProcess, LocalPool, RayExecutor

    configs = [("in-process", 1, InProcess), ("local pool", 1, LocalPool), ("local pool", 2, LocalPool)]
    if not args.no_ray:
        configs += [("ray", 1, RayExecutor), ("ray", 2, RayExecutor)]
    n = args.episodes
    walls: dict[tuple[str, int], list[tuple[float, float]]] = {(name, w): [] for name, w, _ in configs}
    ray_start = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for rep in range(args.repeats):
            for name, w, cls in configs:
                pair = []
                for k in (n, 2 * n):
                    ex = InProcess() if cls is InProcess else LocalPool(w) if cls is LocalPool else RayExecutor(jobs=w)
                    if cls is RayExecutor:
                        t0 = time.perf_counter()
                        ex._connect()
                        ray_start.append(time.perf_counter() - t0)
                    with ex:
                        pair.append(_sweep_once(args.regimen, k, args.seed, ex, out,
                                                f"{name.replace(' ', '-')}-{w}-{k}-{rep}"))
                walls[(name, w)].append(tuple(pair))
                print(f"repeat {rep}: {name:<10} {w} worker(s): {pair[0]:7.2f} s ({n}), {pair[1]:7.2f} s ({2 * n})",
                      file=sys.stderr)

    base = walls[("in-process", 1)]
    cost = [(b2 - b1) / n for b1, b2 in base]  # in-process cost of an additional episode
    c = statistics.median(cost)
    print(f"\n{n} and {2 * n} episodes of {args.regimen.name} per configuration, {args.repeats} repeat(s), medians; "
          f"in-process cost per episode {c * 1000:.0f} ms")
    print(f"{'executor':<11} {'workers':>7} {'wall 2N (s)':>11} {'episodes/s':>10} {'start-up (s)':>12} "
          f"{'overhead/episode (ms)':>21} {'overhead / episode cost':>23}")
    overheads = {}
    for (name, w), ws in walls.items():
        marginal = [(x2 - x1) * w / n for x1, x2 in ws]  # worker seconds per additional episode
        ov = [m - cc for m, cc in zip(marginal, cost)]
        start = [x1 - n * m / w for (x1, _), m in zip(ws, marginal)]
        overheads[(name, w)] = statistics.median(ov)
        wall2 = statistics.median(x2 for _, x2 in ws)
        rate = statistics.median(w / m for m in marginal) if all(m > 0 for m in marginal) else float("nan")
        print(f"{name:<11} {w:>7} {wall2:>11.2f} {rate:>10.2f} {statistics.median(start):>12.2f} "
              f"{statistics.median(ov) * 1000:>21.1f} {statistics.median(o / cc for o, cc in zip(ov, cost)):>22.1%}")
    if ray_start:
        print(f"Ray instance start-up (once per sweep): {statistics.median(ray_start):.1f} s (median)")
        o = max(overheads.get(("ray", 2), 0.0), 0.0)
        print(f"\nProjection for a sweep of 100 such episodes on N nodes of {args.cores} cores (Ray, measured "
              f"cost {c * 1000:.0f} ms + overhead {o * 1000:.1f} ms per episode, start-up excluded):")
        print(f"{'nodes':>5} {'workers':>7} {'episodes/s':>10} {'100 episodes (s)':>16}")
        for nodes in (1, 2, 4, 8, 16):
            k = nodes * args.cores
            waves = -(-100 // k)
            print(f"{nodes:>5} {k:>7} {k / (c + o):>10.1f} {waves * (c + o):>16.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
