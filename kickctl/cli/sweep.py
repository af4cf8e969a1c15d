"""``kickctl sweep``: a grid of regimen variants, one run per cell, trained then evaluated (or ``--resume`` one),
and ``--dry-run``, the plan without training.

The sweep is :func:`kickctl.sweeps` / :func:`kickctl.resume` (:mod:`kickctl.api`), its cells and folder
:mod:`kickctl.sweeps`'s; here are the checks of the flags that do not go together, the progress display
and the printing.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import EXIT_OF_STATUS, EXIT_OK, CliError, _errors, _live_mlflow, _say, _stop_flag, app
from kickctl.cli.options import (Address, Executor, Fsync, Jobs, JsonResult, Mlflow, backend_option, name_option,
                                 out_option)
from kickctl.cli.progress import SweepReporter, stage_units
from kickctl.cli.tables import _print_sweep, _print_sweep_plan

#: the options train and sweep share, in a sweep's words
Backend, Out, Name = backend_option("each regimen's"), out_option("sweeps"), name_option("Sweep")


@app.command()
def sweep(
    regimens: Annotated[Optional[list[Path]], typer.Argument(metavar="REGIMEN...", help="Regimen YAML files (not with --resume).")] = None,
    grid: Annotated[Optional[list[str]], typer.Option("--grid", help="KEY=V1,V2,...: one cell per value, crossed with the other --grid keys and the regimens (repeatable).")] = None,
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="Override for every cell: dotted.key=YAML value (repeatable).")] = None,
    episodes: Annotated[Optional[int], typer.Option(min=1, help="Episodes of every cell (required, but with --resume).")] = None,
    seed: Annotated[Optional[int], typer.Option(help="Root seed of every cell (default: the regimens' own, which must agree).")] = None,
    backend: Backend = None,
    executor: Executor = "local",
    jobs: Jobs = None,
    address: Address = None,
    out: Out = Path("runs"),
    name: Name = None,
    no_evaluate: Annotated[bool, typer.Option("--no-evaluate", help="Do not evaluate the cells after training.")] = False,
    resume: Annotated[Optional[Path], typer.Option(help="Finish a killed or interrupted sweep.")] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="List the cells, their overrides, the episodes and the planned trial budget (every cell checked); write nothing, train nothing.")] = False,
    json_out: JsonResult = False,
    mlflow: Mlflow = None,
    fsync: Fsync = True,
) -> None:
    """Train a grid of regimen variants with the same seeds, one run per cell, then evaluate every cell."""
    from kickctl import api

    with _errors():
        live = _live_mlflow(mlflow)
        if resume is not None:
            clash = [o for o, v in (("REGIMEN", regimens), ("--grid", grid), ("--set", set_), ("--episodes", episodes),
                                    ("--seed", seed), ("--backend", backend), ("--name", name)) if v]
            if clash:
                raise CliError(f"{', '.join(clash)} cannot change a sweep being resumed (it keeps its own settings)")
            if dry_run:
                raise CliError("--dry-run plans a new sweep; it does not go with --resume")
        elif not regimens:
            raise CliError("missing REGIMEN... (regimen YAML files), or --resume SWEEPDIR")
        elif episodes is None:
            raise CliError("missing --episodes N (episodes of every cell)")
        elif dry_run:
            plan = api.sweep_plan(regimens, episodes=episodes, grid=grid or [], sets=set_ or [], seed=seed,
                                  backend=backend)
            _print_sweep_plan(plan["cells"], episodes, plan["seed"], json_out)
            raise typer.Exit(EXIT_OK)
        reporter = None

        def started(sweep_, runs) -> None:
            nonlocal reporter
            reporter = SweepReporter({str(run.path): run.path.name for run, _ in runs}, int(sweep_.record["episodes"]),
                                     units=stage_units([reg for _, reg in runs]))

        def progress(kind, key, payload) -> None:
            reporter.event(kind, key, payload)

        options = dict(executor=executor, jobs=jobs, address=address, evaluate=not no_evaluate, fsync=fsync,
                       progress=live.progress(progress) if live else progress, should_stop=_stop_flag(), log=_say,
                       on_start=started)
        try:
            if resume is not None:
                result = api.resume_sweep(resume, **options)
            else:
                result = api.sweep(regimens, episodes=episodes, grid=grid or [], sets=set_ or [], seed=seed,
                                   backend=backend, out=out, name=name, **options)
        finally:
            if reporter is not None:
                reporter.close()
        if live is not None:
            for t in result.trained:
                live.finish(t.run)
        _print_sweep(result, json_out)
        raise typer.Exit(EXIT_OF_STATUS[result.status])
