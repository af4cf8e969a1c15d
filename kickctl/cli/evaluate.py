"""``kickctl evaluate``: each episode's learned model kicked with its memory frozen, or with ``--at``
its learning curve; the evaluation itself is :mod:`kickctl.evaluation`'s."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import EXIT_FAILED, CliError, _backend, _errors, _learners_available, _say, app
from kickctl.cli.options import JsonResult
from kickctl.cli.tables import _print_curves, _print_evaluations
from kickctl.regimen import ResolvedRegimen, resolve_regimen
from kickctl.runs import Run
from kickctl.training import BackendSpec


def _open_finished_run(path: Path) -> tuple[Run, ResolvedRegimen]:
    run = Run.open(path)
    status = run.status()
    if status == "running":
        owner = run.lock_owner()
        raise CliError(f"run {run.path} is still running (process {owner[0] if owner else '?'}); wait for it to end")
    run.check()  # a damaged log or summary is refused before anything is written
    if status != "completed":
        _say(f"warning: run {run.path} is {status}; using the trials it logged")
    return run, resolve_regimen(run.regimen_yaml)


@app.command()
def evaluate(
    run_dir: Annotated[Path, typer.Argument(metavar="RUN", help="A run directory.")],
    conditions: Annotated[Optional[int], typer.Option(min=1, max=100_000, help="Number of test conditions (default: the regimen's).")] = None,
    grid: Annotated[bool, typer.Option("--grid", help="Goal points on a grid instead of random.")] = False,
    seed: Annotated[Optional[int], typer.Option(help="Seed of the test conditions (default: the regimen's).")] = None,
    at: Annotated[Optional[str], typer.Option(help="Anytime evaluation: the model after its first T1,T2,... trials "
                                                   "(e.g. 10,25,50,100,200,400), written to each episode's curve.json.")] = None,
    json_out: JsonResult = False,
) -> None:
    """Kick with each episode's learned model, memory frozen, over the full range of conditions.

    With --at, the model as it stood after its first t trials (demonstrations
    included) for each t, under the same conditions: each episode's learning curve.
    """
    from kickctl.evaluation import evaluate_run, parse_checkpoints

    with _errors():
        checkpoints = None
        if at is not None:
            try:
                checkpoints = parse_checkpoints(at)
            except ValueError as e:
                raise CliError(f"--at: {e}") from None
        run, resolved = _open_finished_run(run_dir)
        reg = resolved.regimen
        _learners_available(reg)
        if checkpoints is not None:
            _evaluate_curves(run, reg, checkpoints, conditions, "grid" if grid else None, seed, json_out)
            return
        be = _backend(BackendSpec.of(reg))
        try:
            results = evaluate_run(run, reg, be, conditions=conditions, mode="grid" if grid else None, seed=seed,
                                   log=_say)
        finally:
            be.close()
        if not results:
            raise CliError(f"run {run.path} has no logged trials to learn from", EXIT_FAILED)
        run.write_summary()
        figs = []
        try:
            from kickctl.plots import evaluation_figure

            figs = [evaluation_figure(run, min(results))]
        except Exception as e:
            _say(f"warning: could not draw the evaluation figure: {type(e).__name__}: {e}")
        _print_evaluations(run, results, figs, json_out)


def _evaluate_curves(run: Run, reg, at: list[int], conditions, mode, seed, json_out: bool) -> None:
    from kickctl.evaluation import curve_run

    be = _backend(BackendSpec.of(reg))
    try:
        curves = curve_run(run, reg, be, at, conditions=conditions, mode=mode, seed=seed, log=_say)
    finally:
        be.close()
    if not curves:
        raise CliError(f"run {run.path} has no logged trials to learn from", EXIT_FAILED)
    _print_curves(run, at, curves, json_out)
