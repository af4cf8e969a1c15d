"""Calibration tools of the PyBullet scene: the demonstrations, the time-step check, the reach.

``python -m kickctl.backends.pybullet.calibrate`` re-derives the table
:data:`~kickctl.backends.pybullet.demonstrations.DEMONSTRATIONS` (the nominal
kicks of ``h_space`` included) by Newton iteration on the scene itself and
prints it; paste the output over the table in ``demonstrations.py`` when the
scene changes (what each task's kicks are: see that module).

``python -m kickctl.backends.pybullet.calibrate --timestep`` runs the time-step
convergence check (:func:`timestep_check`).

``python -m kickctl.backends.pybullet.calibrate --reach [--analytic]`` measures
how much of the goal mouth the robot reaches with the goal moved to the
distances :data:`REACH_DISTANCES` (:func:`reach_map`, any backend), which is
what the backends' declared :data:`~kickctl.backends.pybullet.backend.REACH`
rests on.

This module uses the backend; the backend never imports it.
"""

from __future__ import annotations

import sys

import numpy as np

from kickctl.backends.pybullet.backend import DEFAULT_APPROACH_STEP, DEFAULT_TIME_STEP, PyBulletBackend
from kickctl.backends.pybullet.demonstrations import ROLLING_SPEEDS, STAND_POINTS
from kickctl.tasks import ROLLING, ROLLING_5D, ROLLING_6D, STAND, get_task

__all__ = ["newton", "calibrate_stand", "calibrate_rolling", "timestep_check", "CHECK_KICKS", "reach_map",
           "reach_table", "REACH_DISTANCES"]


def newton(backend, x0, h0, free, target, measure, *, tol=1e-3, max_iter=12, step=None):
    """Solve ``measure(trial(x0, h)) = target`` for the components ``free`` of ``h``.

    Finite-difference Newton with the step clipped to the parameter box.

    Returns
    -------
    h : ndarray
        The solution (or the last iterate).
    residual : float
        Max-norm of the remaining error.
    """
    space = backend.h_space
    h = np.array(h0, float)
    free = list(free)
    span = (space.high - space.low)[free]
    fd = 1e-3 * span if step is None else np.asarray(step, float)
    target = np.asarray(target, float)
    res = np.inf
    for _ in range(max_iter):
        f0 = measure(backend.trial(x0, h))
        err = f0 - target
        res = float(np.max(np.abs(err)))
        if not np.all(np.isfinite(err)):
            raise RuntimeError(f"infeasible kick while calibrating at h = {h}")
        if res < tol:
            break
        jac = np.empty((len(target), len(free)))
        for k, i in enumerate(free):
            hp = h.copy()
            step_k = fd[k] if h[i] + fd[k] <= space.high[i] else -fd[k]   # stay in the box
            hp[i] += step_k
            jac[:, k] = (measure(backend.trial(x0, hp)) - f0) / step_k
        dh = np.linalg.lstsq(jac, -err, rcond=None)[0]
        h[free] = np.clip(h[free] + dh, space.low[free], space.high[free])
    return h, res


def calibrate_stand(backend):
    """Nominal and demonstrations of the stand task (see the module docstring)."""
    space = backend.h_space
    h0 = np.array(space.nominal, float)
    names = space.names
    free = [names.index("yaw"), names.index("speed")]
    out = []
    for k, (y, z) in enumerate(STAND_POINTS):
        h, res = newton(backend, (), h0, free, (y, z), lambda o: np.asarray(o.crossing))
        out.append(((), tuple(round(float(v), 5) for v in h),
                    f"to (y, z) = ({y}, {z}) m" + (" (nominal)" if k == 0 else "")))
    return out


def calibrate_rolling(backend):
    """Nominal and demonstrations of a rolling task (see the module docstring)."""
    space = backend.h_space
    names = space.names
    h0 = np.array(space.nominal, float)
    task = backend.task
    centre = (0.0, task.goal.height / 2)
    # the nominal: a 2.5 m/s ball at angle 0 into the middle of the mouth
    free2 = [names.index("yaw"), names.index("speed")]
    x_nom = task.x0_at(speed=2.5, angle=0.0)
    h_nom, _ = newton(backend, x_nom, h0, free2, centre, lambda o: np.asarray(o.crossing))
    v_star = np.asarray(backend.trial(x_nom, h_nom).launch_velocity)
    free3 = [names.index("yaw"), names.index("loft"), names.index("speed")]
    out = [(x_nom, tuple(round(float(v), 5) for v in h_nom),
            "2.5 m/s at angle 0 into the middle of the goal (nominal)")]
    for s in ROLLING_SPEEDS:
        if s == 2.5:
            continue
        x0 = task.x0_at(speed=s, angle=0.0)
        h, res = newton(backend, x0, h_nom, free3, v_star,
                        lambda o: np.asarray(o.launch_velocity), tol=2e-3)
        out.append((x0, tuple(round(float(v), 5) for v in h),
                    f"{s} m/s at angle 0 along v = ({v_star[0]:.2f}, {v_star[1]:.2f}, {v_star[2]:.2f}) m/s"))
    # a task whose goal moves: the 2.5 m/s ball into the middle of the goal at each end of its ranges
    for x0 in task.goal_demonstration_x0():
        h, res = newton(backend, x0, h_nom, free2, centre, lambda o: np.asarray(o.crossing))
        where = ", ".join(f"{n} {v:g} m" for n, v in zip(task.x0_names[2:], x0[2:]))
        out.append((x0, tuple(round(float(v), 5) for v in h), f"2.5 m/s at angle 0, {where}, into the middle of the goal"))
    return out


#: kicks of the time-step check: (task name, x0, changes to the nominal h)
CHECK_KICKS = (
    ("stand", (), {}),
    ("stand", (), {"yaw": 0.3, "loft": 0.4, "speed": 6.0}),
    ("stand", (), {"yaw": -0.3, "loft": 0.65, "speed": 7.8}),
    ("rolling", (2.5, 0.0), {}),
    ("rolling", (1.0, 0.7), {"yaw": 0.1, "loft": 0.6}),
    ("rolling", (4.0, -0.7), {"yaw": -0.3, "loft": 0.6, "speed": 13.5}),
)


def _outcomes(name, time_step, approach_step=DEFAULT_APPROACH_STEP):
    """xf of the CHECK_KICKS of task ``name`` at the given steps."""
    with PyBulletBackend(get_task(name), time_step=time_step, approach_step=approach_step) as b:
        rows = []
        for t, x0, kw in CHECK_KICKS:
            if t != name:
                continue
            h = np.array(b.h_space.nominal, float)
            for k, v in kw.items():
                h[b.h_space.names.index(k)] = v
            rows.append(b.trial(x0, h).xf)
    return np.array(rows)


def timestep_check(steps=(1 / 1000, 1 / 2000, 1 / 4000, 1 / 8000, 1 / 16000, 1 / 32000)):
    """Max change of launch velocity and crossing against the finest contact step, per task,
    and the change when the default approach step (1 ms) is halved.

    Returns
    -------
    dict
        task -> {"contact": [(time_step, max |dv| (m/s), max |dc| (m)), ...],
                 "approach_halved": (max |dv|, max |dc|)}.
    """
    out = {}
    for name in ("stand", "rolling"):
        res = {dt: _outcomes(name, dt) for dt in steps}
        ref = res[steps[-1]]
        rows = [(dt, float(np.abs(v[:, :3] - ref[:, :3]).max()),
                 float(np.abs(v[:, 3:] - ref[:, 3:]).max())) for dt, v in res.items()]
        a = _outcomes(name, DEFAULT_TIME_STEP)
        b = _outcomes(name, DEFAULT_TIME_STEP, DEFAULT_APPROACH_STEP / 2)
        out[name] = {"contact": rows,
                     "approach_halved": (float(np.abs(a[:, :3] - b[:, :3]).max()),
                                         float(np.abs(a[:, 3:] - b[:, 3:]).max()))}
    return out


#: goal distances (m) of the reach measurement, per scene
REACH_DISTANCES = {"rolling": (5.5, 6.0, 9.0, 12.0, 12.5), "stand": (2.5, 3.0, 3.6, 3.8)}


def reach_map(backend, x0s, targets, *, samples: int = 300, seed: int = 1, tol: float = 0.01) -> np.ndarray:
    """How close to each target the robot can kick: the smallest crossing error (m) found.

    For each ``x0``: ``samples`` uniform draws of ``h`` from the backend's box, then,
    for each target ``(y, z)``, :func:`newton` on the h components named yaw, loft
    and speed (or swing_speed) from the draw that crossed nearest to it. Works with
    any backend (only ``trial`` and ``h_space`` are used).

    Returns
    -------
    ndarray (len(x0s), len(targets))
        The error (m) of the best kick found; ``inf`` if no draw was feasible.
    """
    space = backend.h_space
    free = [i for i, n in enumerate(space.names) if n in ("yaw", "loft", "speed", "swing_speed")]
    rng = np.random.default_rng(seed)
    targets = np.asarray(targets, float)
    out = np.full((len(x0s), len(targets)), np.inf)

    def crossing(o):
        if not o.feasible:
            return np.full(2, np.nan)
        return np.asarray(o.crossing, float)

    for i, x0 in enumerate(x0s):
        hs = rng.uniform(space.low, space.high, size=(samples, space.dim))
        got = np.array([crossing(backend.trial(x0, h)) for h in hs])
        ok = np.all(np.isfinite(got), axis=1)
        if not ok.any():
            continue
        hs, got = hs[ok], got[ok]
        for j, t in enumerate(targets):
            k = int(np.argmin(np.linalg.norm(got - t, axis=1)))
            best = float(np.linalg.norm(got[k] - t))
            try:
                h, _ = newton(backend, x0, hs[k], free, t, crossing, tol=tol)
                c = crossing(backend.trial(x0, h))
                if np.all(np.isfinite(c)):
                    best = min(best, float(np.linalg.norm(c - t)))
            except RuntimeError:  # the iteration left the feasible region: keep the best draw
                pass
            out[i, j] = best
    return out


def reach_table(backend_of, scene: str, distances=None, *, within: float = 0.1) -> list[dict]:
    """:func:`reach_map` at each goal distance: x0 at the corners and the centre of the task's
    box, targets on a 5 x 4 grid over the goal mouth kept one ball radius inside its edges.

    ``backend_of(task)`` builds the backend for a task (its goal moved). Returns one row per
    distance: ``distance``, ``pairs``, ``reached`` (share within ``within`` m), ``median``
    and ``worst`` error (m).
    """
    import itertools

    base = ROLLING if scene == "rolling" else STAND
    rows = []
    for d in distances or REACH_DISTANCES[scene]:
        task = base.with_goal(distance=d)
        g, r = task.goal, task.ball_radius
        targets = list(itertools.product(np.linspace(-g.width / 2 + r, g.width / 2 - r, 5),
                                         np.linspace(r, g.height - r, 4)))
        if task.x0:
            lo, hi = [c.low for c in task.x0], [c.high for c in task.x0]
            x0s = [tuple(v) for v in itertools.product(*zip(lo, hi))] + [tuple((a + b) / 2 for a, b in zip(lo, hi))]
        else:
            x0s = [()]
        with backend_of(task) as b:
            err = reach_map(b, x0s, targets).ravel()
        rows.append({"distance": d, "pairs": err.size, "reached": float(np.mean(err <= within)),
                     "median": float(np.median(err)), "worst": float(err.max())})
    return rows


def main() -> None:
    if "--reach" in sys.argv:
        if "--analytic" in sys.argv:
            from functools import partial

            from kickctl.backends import make_backend

            backend_of = partial(make_backend, "analytic")   # by name: a backend imports no sibling
        else:
            backend_of = PyBulletBackend
        for scene in ("stand", "rolling"):
            print(f"{scene}: distance (m) | (x0, target) pairs | reached within 0.1 m | median miss (m) | "
                  f"worst miss (m)")
            for row in reach_table(backend_of, scene):
                print(f"  {row['distance']:g} | {row['pairs']} | {row['reached']:.0%} | {row['median']:.3f} | "
                      f"{row['worst']:.2f}", flush=True)
        return
    if "--timestep" in sys.argv:
        for name, r in timestep_check().items():
            print(f"{name}: contact step | max |dv| (m/s) | max |dc| (m)   (against the finest)")
            for dt, dv, dc in r["contact"]:
                print(f"  1/{1 / dt:.0f} s | {dv:.4f} | {dc:.4f}")
            dv, dc = r["approach_halved"]
            print(f"  approach step 1/{1 / DEFAULT_APPROACH_STEP:.0f} -> 1/{2 / DEFAULT_APPROACH_STEP:.0f} s: "
                  f"{dv:.4f} m/s | {dc:.4f} m")
        return

    print("DEMONSTRATIONS = {")
    for task, fn in ((STAND, calibrate_stand), (ROLLING, calibrate_rolling), (ROLLING_5D, calibrate_rolling),
                     (ROLLING_6D, calibrate_rolling)):
        with PyBulletBackend(task) as b:
            rows = fn(b)
        print(f'    "{task.name}": [')
        for x0, h, note in rows:
            print(f"        ({x0!r}, {h!r}, {note!r}),")
        print("    ],")
    print("}")


if __name__ == "__main__":
    main()
