"""Kicks per second through the Gymnasium environments (kickctl.gym), per backend and task, and across workers.

Run by hand: ``python benchmarks/bench_gym.py [--n 200] [--repeats 5] [--workers 2]``. One kick at a time
(``reset`` then ``step``, as an agent's loop does), each row the median of ``--repeats`` batches:

* ``kicks/s``: wall clock, in one process (one core);
* ``kicks/CPU-s``: kicks per second of this process's CPU time, which a shared machine's other work
  disturbs less than the wall clock;
* ``backend/CPU-s``: the same kicks as bare ``Backend.trial`` calls, per CPU second, so that the
  environment's own cost shows.

Two mixes of actions: ``uniform`` over [-1, 1] (an agent exploring: many are refused before anything
runs, or miss), and ``near``, the backend's demonstrations with every component moved by up to 5% of its
range (what a trained policy sends: nearly all are struck). The vector rows run ``--workers`` async worker
processes (``gymnasium.make_vec``, same-step autoreset so that every step is a kick per worker) and give
the total rate and the rate per worker. The machine is shared: read medians, not single numbers.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

import kickctl  # noqa: F401  (registers the ids)

IDS = {"stand": "kickctl/StandKick-v0", "rolling": "kickctl/RollingKick-v0", "rolling-5d": "kickctl/Rolling5D-v0",
       "rolling-6d": "kickctl/Rolling6D-v0"}


def actions(env, mix: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` actions of the mix (see the module docstring)."""
    dim = env.action_space.shape[0]
    if mix == "uniform":
        return rng.uniform(-1.0, 1.0, (n, dim)).astype(np.float32)
    world = env.unwrapped.world
    demos = np.array([world.codec.action(d.h) for d in world.backend.demonstrations()])
    picked = demos[rng.integers(len(demos), size=n)]
    return np.clip(picked + rng.uniform(-0.1, 0.1, (n, dim)), -1.0, 1.0).astype(np.float32)


def rates(env, acts: np.ndarray, repeats: int, seed: int) -> dict[str, float]:
    """Median kicks per wall second and per CPU second through ``env``, bare backend kicks per CPU
    second, and the share of feasible kicks."""
    per = max(1, len(acts) // repeats)
    wall, cpu, bare, feasible, kicks = [], [], [], 0, []
    env.reset(seed=seed)
    for r in range(repeats):
        chunk = acts[r * per:(r + 1) * per]
        t, c = time.perf_counter(), time.process_time()
        for a in chunk:
            _, info = env.reset()
            info = env.step(a)[-1]
            feasible += info["feasible"]
            kicks.append((info["x0"], info["h"]))
        wall.append(len(chunk) / (time.perf_counter() - t))
        cpu.append(len(chunk) / max(time.process_time() - c, 1e-9))
    backend = env.unwrapped.world.backend
    for r in range(repeats):
        chunk = kicks[r * per:(r + 1) * per]
        c = time.process_time()
        for x0, h in chunk:
            backend.trial(x0, h)
        bare.append(len(chunk) / max(time.process_time() - c, 1e-9))
    return {"wall": statistics.median(wall), "cpu": statistics.median(cpu), "bare": statistics.median(bare),
            "feasible": feasible / len(kicks)}


def vector_rate(env_id: str, backend: str, workers: int, acts: np.ndarray, repeats: int, seed: int) -> float:
    """Median kicks per second (all workers together) of an async vector environment."""
    venv = gym.make_vec(env_id, num_envs=workers, vectorization_mode="async", backend=backend,
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    venv.reset(seed=seed)
    steps = len(acts) // workers
    batched = acts[:steps * workers].reshape(steps, workers, -1)
    per = max(1, steps // repeats)
    out = []
    for r in range(repeats):
        chunk = batched[r * per:(r + 1) * per]
        t = time.perf_counter()
        for a in chunk:
            venv.step(a)
        out.append(len(chunk) * workers / (time.perf_counter() - t))
    venv.close()
    return statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="PyBullet kicks per row (the analytic backend: 50 times more)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--backends", default="analytic,pybullet")
    ap.add_argument("--tasks", default=",".join(IDS))
    ap.add_argument("--no-vector", action="store_true", help="skip the vector environment rows")
    args = ap.parse_args()
    rng = np.random.default_rng(2026)
    print(f"{'backend':9} {'task':11} {'mix':8} {'kicks/s':>9} {'kicks/CPU-s':>12} {'backend/CPU-s':>14} {'feasible':>9}")
    for backend in args.backends.split(","):
        n = args.n * (50 if backend == "analytic" else 1)
        for task in args.tasks.split(","):
            env = gym.make(IDS[task], backend=backend)
            for mix in ("uniform", "near"):
                r = rates(env, actions(env, mix, n, rng), args.repeats, seed=1)
                print(f"{backend:9} {task:11} {mix:8} {r['wall']:9.0f} {r['cpu']:12.0f} {r['bare']:14.0f} "
                      f"{r['feasible']:9.0%}")
            if not args.no_vector and task == "rolling":
                acts = actions(env, "near", n, rng)
                total = vector_rate(IDS[task], backend, args.workers, acts, args.repeats, seed=1)
                print(f"{backend:9} {task:11} {'near':8} {total:9.0f} {'':>12} {'':>14} {'':>9}"
                      f"  async vector env, {args.workers} workers: {total / args.workers:.0f} kicks/s per worker")
            env.close()


if __name__ == "__main__":
    main()
