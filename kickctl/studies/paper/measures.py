"""The paper study's measurements made at report time rather than read from its sweeps: the crossing's
sensitivity to each h component, and where one training episode's time goes (cProfile)."""

from __future__ import annotations

import numpy as np

from kickctl.study.common import regimen

__all__ = ["sensitivity", "profile_lines"]


def sensitivity(backend_name: str | None, task_name: str = "rolling") -> list[str]:
    """Central differences of the goal-plane crossing in each h component around the nominal kick.

    Shows which h components move which outcome (and which move none): the evidence behind each
    stage's ``h:`` in the improved regimen. A component whose +step and -step both move z the same
    way sits at an extremum (its local linear fit is flat, so regressing on it learns noise).
    """
    from kickctl.backends import make_backend

    be = make_backend(backend_name or "pybullet", task_name)
    try:
        hs = be.h_space
        h0 = np.array(hs.nominal, float)
        span = hs.high - hs.low
        lines = [f"Crossing change (m) for a step of ±1% of each h component's range around the nominal kick "
                 f"({be.name} backend, {task_name} task); the lateral y then height z:", "",
                 "| x0 (speed, angle) | " + " | ".join(f"{n} +1%: dy, dz | {n} -1%: dy, dz" for n in hs.names) + " |",
                 "|---|" + "---|---|" * hs.dim]
        x0s = [(2.5, 0.0), (1.5, 0.4), (3.5, -0.4)] if task_name == "rolling" else [()]
        for x0 in x0s:
            x = np.array(x0, float)
            base = be.trial(x, h0).crossing
            cells = []
            for j in range(hs.dim):
                for sgn in (1, -1):
                    h = h0.copy()
                    h[j] += sgn * 0.01 * span[j]
                    o = be.trial(x, hs.clip(h))
                    d = o.crossing - base
                    cells.append(f"{d[0]:+.3f}, {d[1]:+.3f}" if o.feasible else str(o.reason))
            lines.append(f"| {x0} | " + " | ".join(cells) + " |")
        return lines
    finally:
        be.close()


def profile_lines(backend_name: str | None, trials: int = 400) -> list[str]:
    """Where one training episode's time goes: cProfile of paper-4stage (as specified) for ``trials``
    trials, split into physics steps, the rest of the contact phase, the flight and the learner."""
    import cProfile
    import pstats

    from kickctl.backends import make_backend
    from kickctl.regimen import load_regimen
    from kickctl.training.episode import train_episode

    reg = load_regimen(regimen("paper-4stage.yaml"), [f"budget={trials}"])
    be = make_backend(backend_name or reg.backend, reg.task)
    try:
        prof = cProfile.Profile()
        prof.enable()
        res = train_episode(reg, be, np.random.SeedSequence(reg.seed).spawn(1)[0])
        prof.disable()
    finally:
        be.close()
    st = pstats.Stats(prof).stats   # {(file, line, name): (cc, nc, tottime, cumtime, callers)}

    def cum(name: str, file_part: str = "") -> tuple[float, int]:
        hits = [(v[3], v[1]) for k, v in st.items() if k[2] == name and file_part in k[0]]
        return (sum(h[0] for h in hits), sum(h[1] for h in hits)) if hits else (0.0, 0)

    total = cum("train_episode", "episode.py")[0]
    trial = cum("trial", "backends/contract.py")[0]   # Backend.trial: every backend's, in the contract
    step, n_steps = cum("<built-in method pybullet.stepSimulation>")
    flight = cum("fly_bounce_roll", "flight.py")[0]
    execute = cum("execute", "pybullet/trial.py")[0]
    learner = cum("predict", "memory.py")[0]
    n = res.trials_total
    if total <= 0 or n == 0:
        return []
    rows = [("the whole episode", total), ("backend trials", trial),
            ("  physics steps (stepSimulation)", step),
            ("  contact phase, Python around the steps (torque control, state reads)", max(execute - step - flight, 0.0)
             if execute else 0.0),
            ("  flight after the ball leaves the foot (RK4, flight.fly_bounce_roll)", flight),
            ("learner (memory.predict: neighbours, PRESS, local fits)", learner)]
    lines = [f"cProfile of one as-specified `paper-4stage` episode of {n} trials on the {be.name} backend "
             f"(profiling slows Python code more than C code, so read shares, not absolute times); "
             f"{n_steps / n:.0f} physics steps per trial:", "",
             "| where | ms per trial | share of the episode |", "|---|---|---|"]
    for label, t in rows:
        lines.append(f"| {label} | {1000 * t / n:.2f} | {t / total:.0%} |")
    return lines
