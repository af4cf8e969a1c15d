"""A stage's demonstrations: the kicks an episode sends before it practises (see docs/algorithm.md).

The first stage's come from the backend (its own demonstrations), from
perturbations of the nominal kick, or from the regimen's explicit list; a later
stage's are perturbations of its own correction, drawn at the stage's
conditions. :func:`plan_demonstrations` tells beforehand what the first stage
will send.
"""

from __future__ import annotations

import numpy as np

from kickctl.backends.contract import Backend, ParameterSpace
from kickctl.learning.stages import StagePlan, make_plans
from kickctl.regimen.schema import BackendDemos, PerturbDemos, Regimen
from kickctl.tasks import task_of

__all__ = ["stage_demonstrations", "plan_demonstrations"]


def _demo_spec(regimen: Regimen, i: int, h_dim: int):
    """Stage ``i``'s demonstrations as the regimen gives them, or the default: the backend's for the first
    stage, perturbations of the stage's own components for a later one."""
    spec = regimen.demonstrations_for(i)
    if spec is None:
        n_own = len(regimen.stages[i].h) or h_dim
        spec = BackendDemos(source="backend") if i == 0 else PerturbDemos(perturb=n_own + 2, scale=0.03)
    return spec


def stage_demonstrations(regimen: Regimen, plan: StagePlan, backend: Backend, h_space: ParameterSpace,
                         rng: np.random.Generator, prior: bool = False
                         ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, str]]:
    """The stage's demonstrations as ``(x0, xf_target, h_stage, note)``; ``h_stage`` absolute for stage 0.

    Perturbations draw their conditions and their noise from ``rng`` (the
    episode's generator), in that order. On a ``prior`` the first stage has
    none: it aims the prior's kicks, which are its demonstrations.

    Raises
    ------
    ValueError
        If a later stage is given the backend's demonstrations (absolute kicks).
    """
    out = []
    if prior and plan.index == 0:
        return out
    spec = _demo_spec(regimen, plan.index, h_space.dim)
    if isinstance(spec, BackendDemos):
        demos = backend.demonstrations()
        if spec.count is not None:
            demos = demos[: spec.count]
        if plan.index > 0:
            raise ValueError(f"stage {plan.name!r}: backend demonstrations give absolute kicks; "
                             "a later stage needs 'perturb' demonstrations or an explicit list")
        for d in demos:
            out.append((np.array(d.x0, float), plan.default_target(), np.array(d.h, float), d.note or "backend"))
    elif isinstance(spec, PerturbDemos):
        span = h_space.high - h_space.low
        if isinstance(spec.scale, dict):
            std = np.array([spec.scale.get(n, 0.0) for n in h_space.names], float)
        else:
            std = spec.scale * span
        own = np.zeros(h_space.dim, bool)
        own[[h_space.names.index(n) for n in (plan.spec.h or h_space.names) if n in h_space.names]] = True
        std = np.where(own, std, 0.0)
        centre = np.array(h_space.nominal, float) if plan.index == 0 else np.zeros(h_space.dim)
        for j in range(spec.perturb):
            x0, xf = plan.draw_goal(rng)
            h = centre if j == 0 else centre + std * rng.standard_normal(h_space.dim)
            out.append((x0, xf, h, "nominal" if j == 0 else f"perturbation {j}"))
    else:  # explicit list
        for d in spec:
            out.append((np.array(d.x0, float), plan.default_target(), np.array(d.h, float), "explicit"))
    return out


def plan_demonstrations(regimen: Regimen, backend: Backend, seed: np.random.SeedSequence):
    """Every (stage index, x0, absolute h) of the first stage's demonstrations, exactly as the
    episode will send them first.

    A later stage's demonstrations are corrections on top of the stages learned
    before it, and their conditions are drawn after those stages' practice, so
    they cannot be known before the episode runs; a backend with a safety
    envelope checks them when they are sent, like every other trial.
    """
    task = task_of(regimen)
    plans = make_plans(regimen, task)
    learn_ss, _ = np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key).spawn(2)
    rng = np.random.default_rng(learn_ss)
    return [(0, x0, h) for x0, _xf, h, _note in stage_demonstrations(regimen, plans[0], backend, backend.h_space, rng)]
