"""Benchmark: learning the stand task through the emulated cell (noisy tracker) vs PyBullet.

Run by hand::

    .venv/bin/python benchmarks/bench_hardware.py [--episodes 10] [--budget 300]

Prints three tables:

1. the flight fit on a seeded set of emulated noisy flights (drag flights with
   bounces, :func:`flight_set`, seen by the paper-like tracker): crossing error
   of the robust fit and of a plain least-squares fit;
2. learning: trials to learn (episodes that converged), evaluation error (mean
   and worst over the paper's five points: the middle and the four corners of
   the goal, inset 0.1 m) and over the regimen's random evaluation, for
   (a) ``--backend hardware`` through the emulated cell with tracker noise and
   (b) the PyBullet backend without noise; the paper's hardware figures are 83
   trials, under 10 cm mean and 18 cm worst case;
3. wall time per trial (median) of each, and the ratio.
"""

from __future__ import annotations

import argparse
import itertools
import logging
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from kickctl.backends.hardware import HardwareBackend
from kickctl.backends.hardware.emulator import NOISY_TRACKER, EmulatedCell, PyBulletWorld
from kickctl.backends.hardware.mocap import fit_flight
from kickctl.backends.physics import drag_per_m, fly_in_time
from kickctl.backends.pybullet import PyBulletBackend
from kickctl.backends.tracking import TrackerModel, plain_fit, simulate_frames
from kickctl.evaluation import evaluate_model
from kickctl.regimen import load_regimen
from kickctl.tasks import STAND
from kickctl.training.episode import train_episode

ROOT = Path(__file__).resolve().parents[1]

PAPER_POINTS = "evaluation.points=[[0.0, 0.5], [-0.9, 0.9], [0.9, 0.9], [-0.9, 0.1], [0.9, 0.1]]"


PLANE = STAND.goal.distance
R = STAND.ball_radius


def true_flight(v, *, rest=(0.0, 0.0, 0.2), t_kick=0.3, t_end=1.6, restitution=0.5):
    """A ball at rest at ``rest``, launched at ``t_kick`` with velocity ``v``: the time-domain
    flight of :func:`kickctl.backends.physics.fly_in_time` with the stand ball's drag, bouncing off
    the ground with ``restitution`` (vertical velocity reversed and scaled; a bounce of less
    than 0.5 m/s ends the record), followed past the goal plane up to ``t_end``. Returns
    (t, pos, crossing (y, z) or None)."""
    k = drag_per_m(R, STAND.ball_mass, 0.47)
    ts, ps = [0.0, t_kick], [np.array(rest, float)] * 2
    pos, vel, t, crossing = np.array(rest, float), np.array(v, float), t_kick, None
    while t < t_end:
        fl = fly_in_time(pos, vel, PLANE if crossing is None else np.inf, k, R, t_max=t_end - t)
        st, xs, ys, zs = fl["samples"]
        ts.extend(t + st[1:])
        ps.extend(np.column_stack([xs, ys, zs])[1:])
        t += fl["t"]
        pos, vel = fl["pos"], fl["vel"]
        if fl["event"] == "plane":
            crossing = pos[1:].copy()
        elif fl["event"] == "ground" and -restitution * vel[2] > 0.5:
            vel = vel * [1.0, 1.0, -restitution]
        else:
            break               # the ball would roll (or went away): the record ends
    return np.array(ts), np.array(ps), crossing


def flight_set(n, seed):
    """The first ``n`` of seeded launches (5-8 m/s toward the goal, +-1.5 m/s sideways, 1.5-3.5 m/s
    up) whose flights cross the goal plane; (t, pos, crossing, v) each."""
    launches = np.random.default_rng(seed).uniform((5.0, -1.5, 1.5), (8.0, 1.5, 3.5), size=(4 * n, 3))
    flights = ((*true_flight(v), v) for v in launches)
    return list(itertools.islice((f for f in flights if f[2] is not None), n))


def fit_table(n: int = 200) -> None:
    rng = np.random.default_rng(2024)
    rob, pla, inl, rms, t_fit = [], [], [], [], []
    for ts, ps, c, _ in flight_set(n, seed=7):
        ft, fp, _ = simulate_frames(ts, ps, TrackerModel(), rng)
        t0 = time.perf_counter()
        f = fit_flight(ft, fp, plane_x=PLANE, ball_radius=R)
        t_fit.append(time.perf_counter() - t0)
        g = plain_fit(ft, fp, plane_x=PLANE)
        rob.append(np.hypot(*(f.crossing - c)) if f.feasible else np.inf)
        pla.append(np.hypot(*(g.crossing - c)) if g.feasible else np.inf)
        inl.append(f.n_inliers / max(f.n_frames, 1))
        rms.append(f.residual_rms)
    rob, pla = np.array(rob), np.array(pla)
    print(f"\n## Flight fit: {n} seeded flights, tracker {TrackerModel().to_dict()}\n")
    print("| fit | median error (cm) | 95th pct (cm) | worst (cm) | within 2 cm |")
    print("|---|---|---|---|---|")
    for name, e in (("robust (RANSAC + soft-L1, drag if supported)", rob), ("plain least squares", pla)):
        print(f"| {name} | {100 * np.median(e):.2f} | {100 * np.percentile(e, 95):.2f} | "
              f"{100 * e.max():.2f} | {np.mean(e < 0.02):.0%} |")
    print(f"\nrobust fit: median inlier share {np.median(inl):.0%}, median residual "
          f"{1000 * np.median(rms):.1f} mm, median fit time {1000 * np.median(t_fit):.1f} ms")


def learn(backend, reg, paper_reg, episodes: int, label: str):
    from kickctl.training import seeds_for

    rows = []
    # the CLI's seeding (SeedSequence(regimen seed).spawn(n)), so `kickctl train ... --episodes N` reproduces a row
    for ep, seed in enumerate(seeds_for(reg.seed, episodes)):
        t0 = time.perf_counter()
        res = train_episode(reg, backend, seed)
        t_train = time.perf_counter() - t0
        ev = evaluate_model(res.model, backend)
        ev5 = evaluate_model(_with_regimen(res.model, paper_reg), backend, conditions=5, mode="points")
        rows.append({"converged": res.converged, "trials": res.trials_total, "t_trial": t_train / res.trials_total,
                     "mean": ev["mean_error"], "worst": ev["worst_error"], "mean5": ev5["mean_error"],
                     "worst5": ev5["worst_error"], "infeasible": ev["n_infeasible"] + ev5["n_infeasible"]})
        print(f"  {label} episode {ep}: {res.status}, {res.trials_total} trials, "
              f"5-point mean {100 * ev5['mean_error']:.1f} cm worst {100 * ev5['worst_error']:.1f} cm, "
              f"random mean {100 * ev['mean_error']:.1f} cm", file=sys.stderr, flush=True)
    return rows


def _with_regimen(model, reg):
    import copy

    m = copy.copy(model)
    m.regimen = reg
    return m


def summarise(label, rows):
    conv = [r for r in rows if r["converged"]]
    tl = [r["trials"] for r in conv]
    f = lambda k: 100 * statistics.mean(r[k] for r in rows)
    w = lambda k: 100 * max(r[k] for r in rows)
    return (f"| {label} | {len(conv)}/{len(rows)} | "
            f"{statistics.mean(tl):.0f} (median {statistics.median(tl):.0f})" if tl else f"| {label} | 0/{len(rows)} | -") + \
        (f" | {statistics.mean(r['trials'] for r in rows):.0f} | {f('mean5'):.1f} | {f('worst5'):.1f} | {w('worst5'):.1f} "
         f"| {f('mean'):.1f} | {f('worst'):.1f} | {sum(r['infeasible'] for r in rows)} |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--budget", type=int, default=None)
    ap.add_argument("--skip-fit", action="store_true")
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    if not args.skip_fit:
        fit_table()
    with PyBulletBackend(STAND) as pb:
        demos = [] if pb.demonstrations() else ["demonstrations={perturb: 5, scale: 0.04}"]
    extra = demos + ([f"budget={args.budget}"] if args.budget else [])
    reg = load_regimen(ROOT / "regimens" / "stand-kick.yaml", extra)
    paper_reg = load_regimen(ROOT / "regimens" / "stand-kick.yaml", extra + [PAPER_POINTS])
    print(f"\n## Learning the stand task ({args.episodes} episodes each; regimen stand-kick.yaml "
          f"{' '.join(extra) or '(as shipped)'})\n", flush=True)
    with EmulatedCell(PyBulletWorld, tracker=NOISY_TRACKER, seed=0) as cell:
        with HardwareBackend(STAND, bridge=cell.address, timeout=10.0) as hw:
            hw_rows = learn(hw, reg, paper_reg, args.episodes, "hardware")
    with PyBulletBackend(STAND) as pb:
        pb_rows = learn(pb, reg, paper_reg, args.episodes, "pybullet")
    print("| backend | converged | trials to learn (converged) | trials (all) | 5-point mean error (cm) | "
          "5-point worst (cm), mean | 5-point worst (cm), max | random-eval mean (cm) | random-eval worst (cm) "
          "| infeasible eval kicks |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    print(summarise("hardware via emulated cell, tracker noise", hw_rows))
    print(summarise("pybullet, no noise", pb_rows))
    print("| paper, hardware (7 runs) | 7/7 | 83 | - | < 10 | 18 | - | - | - | - |")
    hw_t = statistics.median(r["t_trial"] for r in hw_rows)
    pb_t = statistics.median(r["t_trial"] for r in pb_rows)
    print("\n## Wall time per training trial (median over episodes)\n")
    print("| backend | ms per trial | ratio |")
    print("|---|---|---|")
    print(f"| pybullet (baseline) | {1000 * pb_t:.1f} | 1.00 |")
    print(f"| hardware via emulated cell | {1000 * hw_t:.1f} | {hw_t / pb_t:.2f} |")


if __name__ == "__main__":
    main()
