"""The API's results of finished runs: :func:`evaluate` (``kickctl evaluate``) and :func:`compare`
(``kickctl compare-runs``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from kickctl.api.checks import Log, UsageError, checked_backend, learners_available, tell
from kickctl.runs import Run
from kickctl.training import BackendSpec

__all__ = ["evaluate", "compare", "Evaluation", "Comparison"]

@dataclass
class Evaluation:
    """What :func:`evaluate` computed (and wrote) for a run.

    ``episodes``: episode -> its evaluation (``episodes/NNN/evaluation.json``) or, with ``at``, its
    learning curve (``curve.json``); ``figures``: the images drawn; ``stopped``: ``should_stop``
    ended it before every episode was evaluated.
    """

    run: Run
    episodes: dict[int, dict]
    at: list[int] | None = None
    figures: list[Path] = field(default_factory=list)
    stopped: bool = False


@dataclass
class Comparison:
    """What :func:`compare` computed: ``stats`` as ``kickctl compare-runs --json`` prints it (``runs``,
    ``tests``, and ``plot``, ``curves``, ``curves_plot`` where drawn); ``sweep``: the sweep's table
    when one sweep folder was given (:func:`kickctl.comparison.sweep_table`), else None."""

    runs: list[Run]
    stats: dict[str, Any]
    sweep: dict[str, Any] | None = None

    @property
    def rows(self) -> list[dict[str, Any]]:
        """One row of statistics per run (:func:`kickctl.comparison.run_stats`)."""
        return self.stats["runs"]


def evaluate(run: Run | Path | str, *, conditions: int | None = None, grid: bool = False, seed: int | None = None,
             at: str | Sequence[int] | None = None, figures: bool = False, log: Log | None = None,
             should_stop: Callable[[], bool] | None = None) -> Evaluation:
    """Kick with each episode's learned model, memory frozen, over the regimen's range of conditions.

    As ``kickctl evaluate RUN``: each evaluation is written to ``episodes/NNN/evaluation.json`` (or,
    with ``conditions``, ``grid`` or ``seed`` other than the regimen's, beside it to
    ``evaluation-MODE-nN-seedS.json``, named by each result's ``file``) and the run's ``summary.json`` updated. With ``at``, the model as it stood after its first ``t``
    trials (demonstrations included) for each ``t``, each episode's learning curve written to its
    ``curve.json``.

    Parameters
    ----------
    run : Run or path
        A finished (or stopped) run; a run still training is refused.
    conditions : int, optional
        Number of test conditions (default: the regimen's).
    grid : bool
        Goal points on a grid instead of random.
    seed : int, optional
        Seed of the test conditions (default: the regimen's).
    at : str or sequence of int, optional
        Checkpoints (trial counts, ``"10,25,50"`` or ``[10, 25, 50]``) of the learning curves.
    figures : bool
        Draw the evaluation figure (not with ``at``).
    log : callable, optional
        One line per episode evaluated, and the warnings.
    should_stop : callable, optional
        Polled before each condition: once true, the episode under way is left unevaluated and
        so are those after it (the result says ``stopped``; what ended is written and kept).

    Returns
    -------
    Evaluation

    Raises
    ------
    UsageError
        Bad checkpoints, a run still running, or (``failed``) a run with no logged trials.
    RunError
        Not a run, or damaged (nothing is written).
    """
    from kickctl.evaluation import curve_run, evaluate_run, parse_checkpoints
    from kickctl.regimen import resolve_regimen

    checkpoints = None
    if at is not None:
        try:
            checkpoints = parse_checkpoints(at if isinstance(at, str) else ",".join(str(t) for t in at))
        except ValueError as e:
            raise UsageError(f"--at: {e}") from None
    run = run if isinstance(run, Run) else Run.open(run)
    status = run.status()
    if status == "running":
        owner = run.lock_owner()
        raise UsageError(f"run {run.path} is still running (process {owner[0] if owner else '?'}); wait for it to end")
    run.check()  # a damaged log or summary is refused before anything is written
    if status != "completed":
        tell(log, f"warning: run {run.path} is {status}; using the trials it logged")
    reg = resolve_regimen(run.regimen_yaml).regimen
    learners_available(reg)
    mode = "grid" if grid else None
    be = checked_backend(BackendSpec.of(reg))
    try:
        if checkpoints is not None:
            results = curve_run(run, reg, be, checkpoints, conditions=conditions, mode=mode, seed=seed, log=log,
                                should_stop=should_stop)
        else:
            results = evaluate_run(run, reg, be, conditions=conditions, mode=mode, seed=seed, log=log,
                                   should_stop=should_stop)
    finally:
        be.close()
    stopped = should_stop is not None and bool(should_stop())
    if not results and stopped:
        return Evaluation(run, {}, checkpoints, [], True)
    if not results:
        raise UsageError(f"run {run.path} has no logged trials to learn from", failed=True)
    if checkpoints is not None:
        return Evaluation(run, results, checkpoints, [], stopped)
    run.write_summary()
    figs: list[Path] = []
    if figures:
        try:
            from kickctl.plots import evaluation_figure

            first = min(results)
            figs = [evaluation_figure(run, first, file=results[first]["file"])]
        except Exception as e:
            tell(log, f"warning: could not draw the evaluation figure: {type(e).__name__}: {e}")
    return Evaluation(run, results, None, figs, stopped)



def compare(*runs: Run | Path | str, plot: Path | str | None = None,
            curves: Path | str | None = None, log: Log | None = None) -> Comparison:
    """Trials to learn and evaluation errors across episodes, per run, with rank tests between runs.

    As ``kickctl compare-runs RUN...``. Given one sweep folder, its cells are the runs, and the
    comparison holds the sweep's table keyed by its grid values.

    Parameters
    ----------
    *runs : Run or path
        Run directories (or one list of them), or one sweep folder.
    plot : path, optional
        Write box plots and learning curves (a sweep over two keys: heat maps) to this image.
    curves : path, optional
        Write the runs' evaluation mean error against trials (from :func:`evaluate` with ``at``)
        to this image; the curves' statistics go into ``stats["curves"]``.
    log : callable, optional
        Told (a warning) when a sweep's cells differ in task or in how they were evaluated.

    Returns
    -------
    Comparison

    Raises
    ------
    UsageError
        A sweep folder with other folders, ``curves`` where no run has a learning curve, or runs
        of different tasks or evaluated differently (mode, n, seed: :func:`kickctl.comparison.mismatch`).
    RunError
        A folder that is not a run.
    """
    from kickctl.comparison import ComparisonError
    from kickctl.comparison import compare as compare_runs
    from kickctl.comparison import run_curves, sweep_table
    from kickctl.runs import SWEEP_JSON

    if len(runs) == 1 and isinstance(runs[0], (list, tuple)):
        runs = tuple(runs[0])
    paths = [r.path if isinstance(r, Run) else Path(r) for r in runs]
    sweeps = [p for p in paths if (p / SWEEP_JSON).is_file()]
    if sweeps and len(paths) > 1:
        raise UsageError("give one sweep folder, or run directories (a sweep's cells are its run directories)")
    table = sweep_table(sweeps[0]) if sweeps else None
    opened = [Run.open(c["run"]) for c in table["cells"]] if table else [Run.open(p) for p in paths]
    try:  # runs of other tasks, or evaluated another way, are refused; a sweep's cells are warned of
        stats = compare_runs(opened, allow_mixed=table is not None)
    except ComparisonError as e:
        raise UsageError(str(e)) from None
    if stats["mismatch"]:
        tell(log, f"warning: {stats['mismatch']}; their errors measure different things")
    if plot is not None:
        from kickctl.plots import comparison_figure, sweep_heatmap

        if table is not None and len(table["keys"]) == 2:
            sweep_heatmap(table, plot)
        else:
            comparison_figure(opened, plot)
        stats["plot"] = str(plot)
    if curves is not None:
        from kickctl.plots import curves_figure

        stats["curves"] = {r.path.name: run_curves(r) for r in opened}
        if not any(stats["curves"].values()):
            raise UsageError("no run has learning curves: run kickctl evaluate RUN --at T1,T2,... first")
        curves_figure(opened, curves)
        stats["curves_plot"] = str(curves)
    return Comparison(opened, stats, table)

