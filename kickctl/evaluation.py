"""Frozen-memory evaluation: kick with a learned model over the full range of conditions (one procedure, final or anytime).

* :func:`evaluation_conditions`: the test conditions (initial conditions and
  wanted goal-plane crossings), drawn at random, on a grid, or at given points.
* :func:`evaluate_model`: kick with a :class:`~kickctl.learning.model.TrainedModel`
  at those conditions; nothing is stored, the memory stays as it is.
* :func:`rebuild_model`: the model of an episode rebuilt from its trial log, from
  all of it or from its first ``trials`` trials (the model as it stood then),
  with the hyper-parameters the log kept (none optimised again).
* :func:`evaluate_run`: every episode of a run, each written to
  ``episodes/NNN/evaluation.json`` when evaluated as its regimen asks, else beside
  it to ``evaluation-MODE-nN-seedS.json`` (never appended to the training log,
  never replacing the regimen's own evaluation).
* :class:`Carried` and :func:`carried_of`: what an episode of a run made with
  ``kickctl train --init-from`` was trained on (the other run's model, rebuilt
  from the log it carried over), so that its model is rebuilt as it was trained.
* Anytime evaluation: :func:`anytime_models` (the model after the first t
  trials for several t, in one pass over the log), :func:`evaluate_curve`
  (one episode's learning curve) and :func:`curve_run` (every episode's,
  written to ``episodes/NNN/curve.json``).

Evaluation builds on the learning layer (:mod:`kickctl.learning`) and on the
run directories (:mod:`kickctl.runs`); neither imports this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from kickctl.backends.contract import Backend, ParameterSpace, TrialOutcome
from kickctl.learning.model import TrainedModel
from kickctl.record import TrialRecord, as_records, record_floats
from kickctl.regimen.schema import RL_KINDS, Regimen
from kickctl.runs import Run, RunError, evaluation_file, now_iso
from kickctl.tasks import Task, task_of

__all__ = ["evaluation_conditions", "evaluate_model", "rebuild_model", "evaluate_run", "evaluate_episode",
           "evaluation_line", "Carried", "carried_of", "anytime_models", "evaluate_curve", "curve_run", "curve_line", "parse_checkpoints",
           "CURVE_KEYS", "EvaluationStopped", "curve_points"]


class EvaluationStopped(Exception):
    """An evaluation stopped at a condition boundary (a signal asked it to); nothing of it is kept."""


def evaluation_conditions(task: Task, n: int, mode: str, seed: int, margin: float = 0.0,
                          points: Sequence[Sequence[float]] = ()) -> list[tuple[np.ndarray, np.ndarray]]:
    """Test conditions: (x0, wanted crossing (y, z)) over the full ranges and the goal mouth.

    ``random``: uniform draws. ``grid``: goal points on a near-square grid over
    the mouth, initial conditions on a stratified grid (a seeded permutation per
    component). ``points``: the given (y, z), each with drawn x0.
    """
    rng = np.random.default_rng(seed)
    (ylo, yhi), (zlo, zhi) = task.goal.y_range, task.goal.z_range
    ylo, yhi, zlo, zhi = ylo + margin, yhi - margin, zlo + margin, zhi - margin
    x0lo = np.array([c.low for c in task.x0]), np.array([c.high for c in task.x0])
    if mode == "points":
        goals = np.asarray(points, float).reshape(-1, 2)
        x0s = rng.uniform(x0lo[0], x0lo[1], size=(len(goals), len(task.x0)))
    elif mode == "grid":
        ny = max(1, round(math.sqrt(n * (yhi - ylo) / max(zhi - zlo, 1e-9))))
        nz = max(1, math.ceil(n / ny))
        ys = np.linspace(ylo, yhi, ny) if ny > 1 else np.array([0.5 * (ylo + yhi)])
        zs = np.linspace(zlo, zhi, nz) if nz > 1 else np.array([0.5 * (zlo + zhi)])
        goals = np.array([(y, z) for z in zs for y in ys])[:n]
        m = len(goals)
        strata = (np.arange(m) + 0.5) / m
        x0s = np.column_stack([x0lo[0][j] + (x0lo[1][j] - x0lo[0][j]) * rng.permutation(strata)
                               for j in range(len(task.x0))]) if task.x0 else np.zeros((m, 0))
    else:
        goals = np.column_stack([rng.uniform(ylo, yhi, n), rng.uniform(zlo, zhi, n)])
        x0s = rng.uniform(x0lo[0], x0lo[1], size=(n, len(task.x0)))
    return [(x0s[i], goals[i]) for i in range(len(goals))]


def evaluate_model(model: TrainedModel, backend: Backend, *, conditions: int | None = None,
                   mode: str | None = None, seed: int | None = None, tolerance: float | None = None,
                   on_trial: Callable[[dict], None] | None = None,
                   should_stop: Callable[[], bool] | None = None) -> dict[str, Any]:
    """Kick with the frozen model over the full range of conditions and goal points.

    Parameters
    ----------
    model : TrainedModel
        Its regimen's ``evaluation`` settings give the defaults of the options below.
    backend : Backend
        Set up for the model's task.
    conditions, mode, seed, tolerance : optional
        Number of test conditions, ``random`` | ``grid`` | ``points``, the seed of
        the conditions (kick ``i``'s measurement noise is drawn from
        ``default_rng([seed, i])``) and the success tolerance (m; default the
        regimen's evaluation tolerance, else its last stage's).
    on_trial : callable, optional
        Called with each kick's record.
    should_stop : callable, optional
        Polled before each condition; once it is true the evaluation stops there
        (:class:`EvaluationStopped`: a part of an evaluation is not an evaluation).

    Returns
    -------
    dict
        ``n``, ``mode``, ``seed``, ``tolerance``, ``mean_error``, ``median_error``,
        ``worst_error``, ``mean_error_feasible``, ``success_rate``, ``n_infeasible``
        and ``conditions``, one record per kick.

    Notes
    -----
    Infeasible kicks are failures: they count in ``n`` and in the success
    rate, and their error is the distance from the goal point to the farthest
    corner of the goal mouth (a miss is at least as bad as the worst in-goal
    error; :meth:`~kickctl.backends.contract.TrialOutcome.score`), reported separately as
    ``n_infeasible``.

    No kick the backend would refuse is sent: where the model's kick fails the
    backend's :meth:`~kickctl.backends.contract.Backend.feasibility`, the model is
    asked for an executable one (:meth:`~kickctl.learning.model.TrainedModel.predict_feasible`).
    A condition with none is *unreachable*: nothing is executed (``executed``
    False, reason ``"no_feasible_kick"``), it is counted in ``n_unreachable`` and
    named in ``unreachable``, and it is scored as a miss (the skill cannot kick
    there), so it stays in the mean and the worst case; ``mean_error_executed``
    and ``worst_error_executed`` are those of the executed kicks alone, so that
    the two causes of a bad worst case can be told apart.
    """
    ev = model.regimen.evaluation
    n = conditions or ev.conditions
    mode = mode or ev.mode
    seed = ev.seed if seed is None else seed
    tol = tolerance or ev.tolerance or model.regimen.stages[-1].tolerance
    task = model.task
    iy, iz = task.xf_index(("y", "z"))
    kicks = []
    conds = evaluation_conditions(task, n, mode, seed, ev.margin, ev.points)
    planned = _predict_all(model, conds)
    for i, (x0, goal) in enumerate(conds):
        if should_stop is not None and should_stop():
            raise EvaluationStopped(f"stopped after {i} of {len(conds)} conditions")
        target = {"y": float(goal[0]), "z": float(goal[1])}
        xf_target = model.full_target(target)
        h = planned[i] if planned is not None else model.predict(x0, target)
        noise_seed = [int(seed), i]
        executed = True
        if not backend.feasibility(x0, h).ok:   # a kick the backend would refuse is never sent
            h_ok, _ = model.predict_feasible(x0, target, backend.feasible_many)
            if h_ok is None:
                executed = False
            else:
                h = h_ok
        if executed:
            out = backend.trial(x0, h, np.random.default_rng(noise_seed))
        else:
            out = TrialOutcome(feasible=False, reason="no_feasible_kick")
        crossing = out.xf[[iy, iz]]
        feasible, err = out.score(task, goal)
        rec = {"condition": i, "kind": "eval", "x0": record_floats(x0), "target": record_floats(goal),
               "xf_target": record_floats(xf_target), "h": record_floats(h),
               "xf": record_floats(out.xf), "crossing": record_floats(crossing), "error": err,
               "feasible": feasible, "reason": out.reason if not feasible else None, "in_goal": bool(out.in_goal),
               "success": bool(feasible and err < tol), "noise_seed": noise_seed, "executed": executed}
        kicks.append(rec)
        if on_trial is not None:
            on_trial(rec)
    errs = np.array([k["error"] for k in kicks])
    reachable = [k["error"] for k in kicks if k["executed"]]
    return {
        "n": len(kicks), "mode": mode, "seed": seed, "tolerance": tol,
        "mean_error": float(errs.mean()), "median_error": float(np.median(errs)),
        "worst_error": float(errs.max()),
        "mean_error_feasible": float(np.mean([k["error"] for k in kicks if k["feasible"]]))
        if any(k["feasible"] for k in kicks) else None,
        "success_rate": float(np.mean([k["success"] for k in kicks])),
        "n_infeasible": int(sum(k["executed"] and not k["feasible"] for k in kicks)),
        "n_unreachable": len(kicks) - len(reachable),
        "unreachable": [k["condition"] for k in kicks if not k["executed"]],
        "mean_error_executed": float(np.mean(reachable)) if reachable else None,
        "worst_error_executed": float(np.max(reachable)) if reachable else None,
        "conditions": kicks,
    }


def _predict_all(model: TrainedModel, conds) -> list[np.ndarray] | None:
    """``model.predict`` for every condition in one batched call of the learner, when the model is one
    stage on no prior whose learner batches (``predict_many``: the forward model's vectorised solve,
    the same answers as one condition at a time); None otherwise (the caller predicts one by one)."""
    if hasattr(model, "predict_all"):   # an RL or ES peer's policy (kickctl.learning.peer_policy.PeerModel)
        return model.predict_all(conds)
    stack = model.stack
    if len(model.plans) != 1 or not stack.predicts_outcomes(0) or len(stack.memories[0]) == 0 or not conds:
        return None
    plan, learner, memory = model.plans[0], stack.learners[0], stack.memories[0]
    xfs = [model.full_target({"y": float(goal[0]), "z": float(goal[1])}) for _, goal in conds]
    U = [plan.input_of(np.asarray(x0, float), xf) for (x0, _), xf in zip(conds, xfs)]
    boxes = [stack.box(0, np.asarray(x0, float), xf) for (x0, _), xf in zip(conds, xfs)]
    out = learner.predict_many(memory, np.array(U), boxes)
    return [model.h_space.clip(stack.stage_vector(0, y)) for y, _ in out]


@dataclass(frozen=True)
class Carried:
    """The model an initialised episode was trained on: another run's regimen and the trial log
    of its episode, carried over (picklable, so a worker rebuilds it without files)."""

    regimen: Regimen
    records: tuple
    source: str = ""     #: which run (its name: run.json has its path) and episode

    def model(self, h_space: ParameterSpace) -> TrainedModel:
        """The carried episode's model (the prior of the episode that carries it)."""
        return TrainedModel.from_records(self.regimen, task_of(self.regimen), h_space, as_records(self.records))

    def prior(self, regimen: Regimen, h_space: ParameterSpace):
        """What an episode of ``regimen`` initialised from it starts from: where its first stage is
        learned by a Gaussian process (:data:`~kickctl.learning.stages.CARRYING_LEARNERS`), the carried
        trials as experiences of another world (:class:`~kickctl.learning.stages.CarriedExperiences`);
        else the carried episode's model, which the first stage aims (:meth:`model`)."""
        from kickctl.learning.stages import CARRYING_LEARNERS, CarriedExperiences, first_stage_kind

        if first_stage_kind(regimen) in CARRYING_LEARNERS:
            return CarriedExperiences.of(as_records(self.records))
        return self.model(h_space)


def carried_of(run: Run, episode: int) -> Carried | None:
    """What episode ``episode`` of ``run`` was initialised from (None for a run trained from scratch).

    Raises
    ------
    RunError
        If the carried log or regimen is missing or damaged, or its digest is not the one
        ``run.json`` recorded.
    """
    import hashlib

    from kickctl.regimen import RegimenError, regimen_from_text

    init = run.info().get("init_from")
    if not init:
        return None
    entry = next((e for e in init.get("episodes", []) if e.get("episode") == episode), None)
    if entry is None:
        raise RunError(f"{run.run_json}: init_from names no carried log for episode {episode}; the run's "
                       "record is damaged")
    path = run.carried_trials_path(episode)
    try:
        data = path.read_bytes()
        text = run.carried_regimen_yaml.read_text(encoding="utf-8")
    except OSError as e:
        raise RunError(f"cannot read what run {run.path} was initialised from: {e}") from None
    if hashlib.sha256(data).hexdigest() != entry.get("sha256"):
        raise RunError(f"{path} is not the log run.json recorded (sha256 differs); the run is left as it is")
    try:
        regimen = regimen_from_text(text, str(run.carried_regimen_yaml)).regimen
    except RegimenError as e:
        raise RunError(f"the carried regimen is not valid: {e}") from None
    return Carried(regimen, tuple(run.carried_trials(episode)),
                   f"{Path(str(init.get('run'))).name} episode {int(entry.get('from_episode', 0)):03d}")


def rebuild_model(regimen: Regimen, task: Task, h_space: ParameterSpace, records: Iterable[TrialRecord],
                  trials: int | None = None, prior: TrainedModel | None = None) -> TrainedModel:
    """The model of an episode rebuilt from its trial log.

    Parameters
    ----------
    regimen : Regimen
        The run's resolved regimen.
    task : Task
    h_space : ParameterSpace
        The backend's trajectory parameters.
    records : iterable of dict
        The episode's trial records (``trials.jsonl``).
    trials : int, optional
        Rebuild from the records of the first ``trials`` trials only (trial
        indices below it): the model as it stood after them. Default: every record.
    prior : TrainedModel or CarriedExperiences, optional
        What the episode was initialised from (:meth:`Carried.prior`), if it was.
    """
    records = as_records(records)
    if trials is not None:
        records = [r for r in records if r.trial < trials]
    return TrainedModel.from_records(regimen, task, h_space, records, prior=prior)


def evaluate_run(run: Run, regimen: Regimen, backend: Backend, *, conditions: int | None = None,
                 mode: str | None = None, seed: int | None = None, episodes: list[int] | None = None,
                 log: Callable[[str], None] | None = None,
                 should_stop: Callable[[], bool] | None = None) -> dict[int, dict]:
    """Evaluate every episode of ``run`` that logged trials, and write each evaluation.

    Parameters
    ----------
    run : Run
    regimen : Regimen
        The run's resolved regimen.
    backend : Backend
        Built for the regimen's task.
    conditions, mode, seed : optional
        Override the regimen's ``evaluation`` settings (see :func:`evaluate_model`).
    episodes : list of int, optional
        Only these episodes (default: all).
    log : callable, optional
        Receives one progress line per episode.
    should_stop : callable, optional
        Polled before each condition: once true, the episode under way is left unevaluated
        (nothing written for it) and so are those after it; what ended is kept and returned.

    Returns
    -------
    dict
        Episode index -> the evaluation, as written to ``episodes/NNN/<file>``:
        :func:`evaluate_model`'s result with ``episode``, ``evaluated_at``,
        ``trials_learned_from`` and ``training_status``, and (not written) ``file``:
        ``evaluation.json`` when ``conditions``, ``mode`` and ``seed`` are the
        regimen's own (or not given), else ``evaluation-MODE-nN-seedS.json``
        (:func:`kickctl.runs.evaluation_file`), so that another evaluation never
        replaces the regimen's. An episode without logged trials, or whose first
        stage has no feasible demonstration (nothing to kick with), is left out and not written.
    """
    ev = regimen.evaluation
    own = conditions in (None, ev.conditions) and mode in (None, ev.mode) and seed in (None, ev.seed)
    task = task_of(regimen)
    todo = list(episodes if episodes is not None else range(run.episodes()))
    # every log and summary is read before the first evaluation is written: a damaged one
    # (RunError) leaves the run as it was
    logs = {i: run.trials(i) for i in todo}
    summaries = {i: run.episode_summary(i) or {} for i in todo}
    carried = {i: carried_of(run, i) for i in todo}
    out: dict[int, dict] = {}
    for i in todo:
        try:
            result = evaluate_episode(regimen, backend, logs[i], episode=i, training_status=summaries[i].get("status"),
                                      conditions=conditions, mode=mode, seed=seed, task=task, carried=carried[i],
                                      should_stop=should_stop,
                                      episode_dir=run.episode_dir(i))
        except EvaluationStopped as e:
            if log:
                log(f"episode {i:03d}: {e}; not evaluated")
            break
        if isinstance(result, str):
            if log:
                log(f"episode {i:03d}: {result}; not evaluated")
            continue
        file = evaluation_file(result["mode"], result["n"], result["seed"], own=own)
        run.write_evaluation(i, result, file)
        out[i] = {**result, "file": file}
        if log:
            log(evaluation_line(result))
    return out


def evaluate_episode(regimen: Regimen, backend: Backend, records: Sequence[TrialRecord], *, episode: int,
                     training_status: str | None = None, conditions: int | None = None, mode: str | None = None,
                     seed: int | None = None, task: Task | None = None, carried: Carried | None = None,
                     should_stop: Callable[[], bool] | None = None,
                     episode_dir: Path | str | None = None) -> dict | str:
    """Evaluate one episode from its trial log (and, for an initialised episode, what it
    carried over): the evaluation to write, or why there is none.

    An RL or ES peer's episode (``learner: {kind: sb3 | cmaes}``) is evaluated with its last policy
    checkpoint under ``episode_dir`` (:func:`kickctl.learning.peer_policy.peer_model`; the result's
    ``policy_at`` says after how many trials).

    Returns
    -------
    dict or str
        :func:`evaluate_model`'s result with ``episode``, ``evaluated_at``,
        ``trials_learned_from`` (this episode's trials), ``training_status`` and, for an
        initialised episode, ``carried_trials`` and ``carried_from``; or, for an episode with no
        logged trials or no feasible first-stage demonstration (nothing to kick
        with), a short reason.
    """
    if not records:
        return "no trials logged"
    task = task or task_of(regimen)
    peer = _peer_model(regimen, task, backend.h_space, episode_dir, None)
    if isinstance(peer, str):
        return peer
    prior = None if carried is None else carried.prior(regimen, backend.h_space)
    model = peer or rebuild_model(regimen, task, backend.h_space, records, prior=prior)
    if not model.usable:
        return "no feasible demonstration of the first stage, nothing to kick with"
    result = evaluate_model(model, backend, conditions=conditions, mode=mode, seed=seed, should_stop=should_stop)
    if peer is not None:
        result["policy_at"] = peer.policy_at
    init = {} if carried is None else {"carried_trials": len(carried.records), "carried_from": carried.source}
    return {"episode": episode, "evaluated_at": now_iso(), "trials_learned_from": len(records),
            **init, "training_status": training_status, **result}


def _peer_model(regimen: Regimen, task: Task, h_space, episode_dir, trials: int | None):
    """An RL or ES peer's model after ``trials`` trials (:func:`kickctl.learning.peer_policy.peer_model`), a reason
    string when it has no checkpoint, or None for a regimen of another learner."""
    from kickctl.regimen.schema import RL_KINDS

    if regimen.learner.kind not in RL_KINDS:
        return None
    from kickctl.learning.peer_policy import peer_model

    model = None if episode_dir is None else peer_model(regimen, task, h_space, episode_dir, trials)
    return model if model is not None else "no policy checkpoint of the agent under the episode's folder"


def evaluation_line(result: dict) -> str:
    """One progress line for an episode's evaluation."""
    return (f"episode {result['episode']:03d}: mean error {result['mean_error']:.4g} m, success "
            f"{result['success_rate']:.0%} over {result['n']} kicks ({result['n_infeasible']} infeasible)")


# ---------------------------------------------------------------------------
# anytime evaluation: the model after its first t trials
# ---------------------------------------------------------------------------

#: The evaluation results a learning curve keeps at each point (besides ``trials`` and ``final``).
CURVE_KEYS = ("mean_error", "median_error", "worst_error", "success_rate", "n")


def parse_checkpoints(text: str) -> list[int]:
    """``"10,25,50"`` -> ``[10, 25, 50]``: whole numbers >= 1, ascending, each once; ValueError otherwise."""
    items = [t.strip() for t in text.split(",")]
    try:
        at = [int(t) for t in items]
    except ValueError:
        raise ValueError(f"expected whole numbers of trials separated by commas, such as 10,25,50 (got {text!r})") \
            from None
    if not at or any(t < 1 for t in at) or any(b <= a for a, b in zip(at, at[1:])):
        raise ValueError(f"expected ascending whole numbers of trials >= 1, each once, such as 10,25,50 (got {text!r})")
    return at


def anytime_models(regimen: Regimen, task: Task, h_space: ParameterSpace, records: Sequence[TrialRecord],
                   at: Sequence[int], prior: TrainedModel | None = None
                   ) -> Iterator[tuple[int, TrainedModel | None, bool]]:
    """The model after the first ``t`` trials, for each ``t`` of ``at`` (ascending), from one pass over the log.

    Yields ``(t, model, final)``: ``model`` is what :func:`rebuild_model` gives
    for ``trials=t`` (the same records in the same order, so the same model),
    or None when it cannot kick yet (no feasible first-stage demonstration);
    ``final`` is True once ``t`` reaches the episode's logged trials, and every
    such ``t`` gets the final model. The model yielded is extended afterwards:
    use it before asking for the next one.

    Demonstrations count as trials. A checkpoint inside the first stage's
    demonstrations gets a model of its own (the ``demonstrated`` conditions are
    bound to the demonstrations it has); past them, one model grows from
    checkpoint to checkpoint. A Gaussian-process learner takes the
    hyper-parameters each refit logged (trial record version 2) and optimises
    none; on an older log it optimises them once per checkpoint (at its refit
    size then; the chain before it cached), not once per refit size of the schedule.

    ``prior``: what an ``--init-from`` episode was trained on
    (:meth:`Carried.prior`); its carried trials are not counted in ``t``.
    """
    records = sorted(as_records(records), key=lambda r: r.trial)
    total = len(records)
    demos = next((j for j, r in enumerate(records) if not (r.kind == "demo" and r.stage == 0)), total)
    model, upto, final_model = None, 0, None
    for t in at:
        n = min(int(t), total)
        final = n == total
        if final and final_model is not None:
            yield int(t), final_model, True
            continue
        if n <= demos:
            current = TrainedModel.from_records(regimen, task, h_space, records[:n], prior=prior)
        else:
            if model is None:
                model, upto = TrainedModel.from_records(regimen, task, h_space, records[:n], prior=prior), n
            model.extend(records[upto:n])
            upto = n
            current = model
        current = current if current.usable else None
        if final:
            final_model = current
        yield int(t), current, final


def evaluate_curve(regimen: Regimen, backend: Backend, records: Sequence[TrialRecord], at: Sequence[int], *,
                   episode: int, conditions: int | None = None, mode: str | None = None, seed: int | None = None,
                   task: Task | None = None, carried: Carried | None = None,
                   should_stop: Callable[[], bool] | None = None,
                   episode_dir: Path | str | None = None) -> dict:
    """One episode's learning curve: its model after the first t trials, for each t of ``at``, evaluated.

    An RL or ES peer's model after t trials is its policy checkpoint at or below t under
    ``episode_dir`` (:func:`kickctl.learning.peer_policy.peer_model`): each point's ``policy_at`` says which,
    and :func:`curve_line` says so where it is not t.

    Every point is evaluated by :func:`evaluate_model` under the same
    conditions (the regimen's ``evaluation``, or ``conditions``, ``mode`` and
    ``seed``), memory frozen, so the final point is the episode's evaluation.
    An ``--init-from`` episode's model is rebuilt on what it ``carried`` (:func:`carried_of`).

    Returns
    -------
    dict
        ``episode``, ``evaluated_at``, ``trials_logged``, ``mode``, ``seed``,
        ``tolerance`` and ``points``: one per t, in order, ``{"trials": t,
        "mean_error", "median_error", "worst_error", "success_rate", "n",
        "final"}``; a point whose model cannot kick yet has ``n`` 0 and the
        errors and success rate None.
    """
    task = task or task_of(regimen)
    points, result, final_result = [], None, None
    prior = None if carried is None else carried.prior(regimen, backend.h_space)
    models = _peer_models(regimen, task, backend.h_space, episode_dir, len(records), at) \
        if regimen.learner.kind in RL_KINDS else anytime_models(regimen, task, backend.h_space, records, at, prior=prior)
    for t, model, final in models:
        if model is None:
            points.append({"trials": t, **{k: None for k in CURVE_KEYS}, "n": 0, "final": final})
            continue
        if final and final_result is not None:
            result = final_result  # every t past the log: the final model, evaluated once
        else:
            result = evaluate_model(model, backend, conditions=conditions, mode=mode, seed=seed,
                                    should_stop=should_stop)
            final_result = result if final else None
        points.append({"trials": t, **{k: result[k] for k in CURVE_KEYS}, "final": final,
                       **({"policy_at": model.policy_at} if hasattr(model, "policy_at") else {})})
    ev = regimen.evaluation
    return {"episode": episode, "evaluated_at": now_iso(), "trials_logged": len(records),
            "mode": mode or ev.mode, "seed": ev.seed if seed is None else seed,
            "tolerance": result["tolerance"] if result else None, "points": points}


def _peer_models(regimen, task, h_space, episode_dir, logged: int, at):
    """:func:`anytime_models` of an RL or ES peer: ``(t, its model after min(t, logged) trials or None, final)``."""
    for t in at:
        model = _peer_model(regimen, task, h_space, episode_dir, min(int(t), logged))
        yield int(t), None if isinstance(model, str) else model, int(t) >= logged


def curve_run(run: Run, regimen: Regimen, backend: Backend, at: Sequence[int], *, conditions: int | None = None,
              mode: str | None = None, seed: int | None = None, episodes: list[int] | None = None,
              log: Callable[[str], None] | None = None,
              should_stop: Callable[[], bool] | None = None) -> dict[int, dict]:
    """The learning curve of every episode of ``run`` that logged trials, each written to
    ``episodes/NNN/curve.json`` (see :func:`evaluate_curve`); ``{episode: curve}``. Once
    ``should_stop`` is true (polled before each condition) the curve under way is not written,
    nor those after it."""
    task = task_of(regimen)
    todo = list(episodes if episodes is not None else range(run.episodes()))
    logs = {i: run.trials(i) for i in todo}  # every log read before the first curve is written
    carried = {i: carried_of(run, i) for i in todo}
    out: dict[int, dict] = {}
    for i in todo:
        if not logs[i]:
            if log:
                log(f"episode {i:03d}: no trials logged; no curve")
            continue
        try:
            out[i] = curve = evaluate_curve(regimen, backend, logs[i], at, episode=i, conditions=conditions,
                                            mode=mode, seed=seed, task=task, carried=carried[i],
                                            should_stop=should_stop, episode_dir=run.episode_dir(i))
        except EvaluationStopped as e:
            if log:
                log(f"episode {i:03d}: {e}; no curve")
            break
        run.write_curve(i, curve)
        if log:
            log(curve_line(curve))
    return out


def curve_points(points: Sequence[dict], last: int) -> list[dict]:
    """A learning curve's points ending at trial ``last``: the checkpoints past it (the final model,
    asked for at more trials than were logged) become one point at ``last``, or none if ``last`` is
    a checkpoint itself; a curve is not drawn past the trials that were run."""
    out, ended = [], False
    for p in sorted(points, key=lambda p: p["trials"]):
        if int(p["trials"]) <= last:
            out.append(p)
            ended = int(p["trials"]) == last
        elif not ended:
            out.append({**p, "trials": int(last), "asked": int(p["trials"])})
            ended = True
    return out


def curve_line(curve: dict) -> str:
    """One progress line for an episode's learning curve."""
    pts = ", ".join(f"{p['trials']}{'*' if p['final'] else ''}: "
                    + ("-" if p["mean_error"] is None else f"{p['mean_error']:.3g}")
                    + (f" (policy of {p['policy_at']})" if p.get("policy_at", p["trials"]) != p["trials"] else "")
                    for p in curve_points(curve["points"], curve["trials_logged"]))
    return f"episode {curve['episode']:03d}: mean error after t trials (* final) {pts}"
