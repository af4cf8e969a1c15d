"""The peers study's measurement made at report time rather than read from its runs: each learner's
compute per trial as the memory grows, on one logged episode's trials."""

from __future__ import annotations

import time

import numpy as np

from kickctl.studies.peers.cells import CREPS_BUDGET, METHODS, TaskDef, cell_grid, tuned
from kickctl.study.common import regimen

__all__ = ["compute_per_trial"]


def compute_per_trial(records: list, task: TaskDef, backend: str | None,
                      sizes=(25, 50, 100, 200, 400), methods=METHODS) -> dict[str, dict[int, float]]:
    """Milliseconds a trial costs each learner at memory sizes ``sizes``, on one data stream.

    The records of one logged episode (first stage only) are fed one at a time to
    a model of each method (:meth:`TrainedModel.extend
    <kickctl.learning.model.TrainedModel.extend>`: the memory store, and the
    learner's observation, which updates a C-REPS policy when a batch fills),
    followed by the next trial's prediction (which refits a GP whose memory grew;
    BoTorch's acquisition optimisation; a C-REPS policy draw instead, or for GPREPS the
    draw after its forward model's refit and policy updates on artificial rollouts). Each figure is the mean process time over the
    trials whose memory size is within 20 % of the size (amortised: the GP
    hyper-parameter optimisations in that window included).
    """
    from kickctl.backends import make_backend
    from kickctl.evaluation import rebuild_model
    from kickctl.regimen import load_regimen
    from kickctl.tasks import task_of

    stream = [r for r in records if r.stage == 0][: int(max(sizes) * 1.25) + 2]
    out: dict[str, dict[int, float]] = {}
    rng = np.random.default_rng(0)
    from kickctl.learning.gp.likelihood import REFITS

    for m in (m for m in methods if m.runs_on(task)):
        # every method pays its own hyper-parameter optimisations: the learners' models keep optimised kernels
        # per data prefix in the process's cache, and a second GP forward model on the same stream would
        # otherwise find them all cached
        REFITS.clear()
        sets = [f"{k}={v}" for k, v in cell_grid(task, tuned(task, m), CREPS_BUDGET, backend == "analytic")]
        reg = load_regimen(regimen(task.regimen), sets + ([f"backend={backend}"] if backend else []))
        be = make_backend(reg.backend, reg.task, **reg.backend_options)
        h_space = be.h_space
        be.close()
        model = rebuild_model(reg, task_of(reg), h_space, [])
        plan, learner = model.stack.plans[0], model.stack.learners[0]
        times: dict[int, list[float]] = {}
        for rec, nxt in zip(stream, stream[1:]):
            x0, xf = nxt.x0, nxt.xf_target
            t0 = time.process_time()
            model.extend([rec])
            if m.creps is not None or m.gpreps is not None:  # a policy draw (GPREPS: after its refit and updates)
                learner.sample(plan.input_of(x0, xf), rng)
            elif len(model.stack.memories[0]):
                model.stack.stage_output(0, x0, xf)
            times.setdefault(len(model.stack.memories[0]), []).append((time.process_time() - t0) * 1e3)
        out[m.key] = {s: float(np.mean([v for n, vs in times.items() if abs(n - s) <= max(2, 0.2 * s) for v in vs]))
                      for s in sizes if any(abs(n - s) <= max(2, 0.2 * s) for n in times)}
    return out
