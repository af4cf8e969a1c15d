"""Evaluation of a run: rebuild each episode's model from its log and kick with it, memory frozen.

Thin glue between :mod:`kickctl.runs` and
:func:`kickctl.learning.episode.evaluate_model`: the evaluation kicks are
written to ``episodes/NNN/evaluation.json``, never appended to the training log.
"""

from __future__ import annotations

from typing import Callable

from kickctl.runs import Run, now_iso

__all__ = ["evaluate_run"]


def evaluate_run(run: Run, regimen, backend, *, conditions: int | None = None, mode: str | None = None,
                 seed: int | None = None, episodes: list[int] | None = None,
                 log: Callable[[str], None] | None = None) -> dict[int, dict]:
    """Evaluate every episode of ``run`` that logged trials.

    Parameters
    ----------
    run : Run
    regimen : Regimen
        The run's resolved regimen.
    backend : Backend
        Built for the regimen's task.
    conditions, mode, seed : optional
        Override the regimen's ``evaluation`` settings.
    episodes : list of int, optional
        Only these episodes (default: all).
    log : callable, optional
        Receives one progress line per episode.

    Returns
    -------
    dict
        Episode index -> the evaluation (as written to ``evaluation.json``).
    """
    from kickctl.learning.episode import TrainedModel, evaluate_model
    from kickctl.tasks import get_task

    task = get_task(regimen.task)
    out: dict[int, dict] = {}
    for i in (episodes if episodes is not None else range(run.episodes())):
        records = run.trials(i)
        if not records:
            if log:
                log(f"episode {i:03d}: no trials logged, not evaluated")
            continue
        model = TrainedModel.from_records(regimen, task, backend.h_space, records)
        if not model.usable:
            if log:
                log(f"episode {i:03d}: no feasible demonstration of the first stage, nothing to kick with; not evaluated")
            continue
        result = evaluate_model(model, backend, conditions=conditions, mode=mode, seed=seed)
        summary = run.episode_summary(i) or {}
        result = {"episode": i, "evaluated_at": now_iso(), "trials_learned_from": len(records),
                  "training_status": summary.get("status"), **result}
        run.write_evaluation(i, result)
        out[i] = result
        if log:
            log(f"episode {i:03d}: mean error {result['mean_error']:.4g} m, success {result['success_rate']:.0%} "
                f"over {result['n']} kicks ({result['n_infeasible']} infeasible)")
    return out
