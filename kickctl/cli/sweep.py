"""``kickctl sweep``: a grid of regimen variants, one run per cell, trained then evaluated (or ``--resume`` one),
and ``--dry-run``, the plan without training.

The cells, their checks and the sweep folder are :mod:`kickctl.sweep`'s; here are the argument
checks, the executor and the printing.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import (EXIT_OF_STATUS, EXIT_OK, CliError, _check_backend_flag, _errors, _executor,
                                _learners_available, _live_mlflow, _say, _stop_flag, app)
from kickctl.cli.options import (Address, Executor, Fsync, Jobs, JsonResult, Mlflow, backend_option, name_option,
                                 out_option)
from kickctl.cli.progress import SweepReporter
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
    from kickctl import sweep as sw
    from kickctl.executors import InProcess

    with _errors():
        live = _live_mlflow(mlflow)
        if resume is not None:
            clash = [o for o, v in (("REGIMEN", regimens), ("--grid", grid), ("--set", set_), ("--episodes", episodes),
                                    ("--seed", seed), ("--backend", backend), ("--name", name)) if v]
            if clash:
                raise CliError(f"{', '.join(clash)} cannot change a sweep being resumed (it keeps its own settings)")
            if dry_run:
                raise CliError("--dry-run plans a new sweep; it does not go with --resume")
            sweep_ = sw.open_sweep(resume)
            backends_used = {json.loads((sweep_.path / c["run"] / "run.json").read_text()).get("backend")
                             for c in sweep_.record["cells"] if (sweep_.path / c["run"] / "run.json").is_file()}
            ex = _executor(executor, jobs, address, backends_used)
            runs = sw.resume_sweep(sweep_)
            built: dict = {}
        else:
            if not regimens:
                raise CliError("missing REGIMEN... (regimen YAML files), or --resume SWEEPDIR")
            if episodes is None:
                raise CliError("missing --episodes N (episodes of every cell)")
            _check_backend_flag(backend)
            try:
                grid_items = sw.parse_grid(grid or [])
            except sw.GridError as e:
                raise CliError(str(e)) from None
            cells = sw.plan_cells([str(r) for r in regimens], grid_items)
            resolved = sw.resolve_cells(cells, set_ or [], seed, backend)
            for r in resolved:
                _learners_available(r.regimen)
            seeds = {r.regimen.seed for r in resolved}
            if len(seeds) > 1:
                raise CliError(f"the cells' regimens have different seeds ({', '.join(map(str, sorted(seeds)))}): "
                               "give --seed S for all of them")
            root_seed = seeds.pop()
            if dry_run:
                raise typer.Exit(_sweep_dry_run(cells, resolved, set_ or [], seed, backend, episodes, root_seed,
                                                json_out))
            ex = _executor(executor, jobs, address, {r.regimen.backend for r in resolved})
            built = sw.backends_for(resolved)
            try:
                sw.check_cells(cells, resolved, built)  # every cell checked before any trial runs
                sweep_, runs = sw.create_sweep(out, name, cells, resolved, sets=set_ or [], seed=root_seed,
                                               episodes=episodes, backend=backend, grid=grid_items,
                                               executor=executor, jobs=ex.workers, backends=built)
            except BaseException:
                for b in built.values():
                    b.close()
                raise
        n_eps = int(sweep_.record["episodes"])
        _say(f"sweep {sweep_.path}: {len(sweep_.record['cells'])} cell(s) x {n_eps} episode(s), "
             f"seed {sweep_.record['seed']}, {ex.name} executor" + (f", {ex.workers} at once" if ex.workers > 1 else ""))
        if isinstance(ex, InProcess):
            ex = InProcess(built)
        else:
            for b in built.values():
                b.close()
            built = {}
        reporter = SweepReporter({str(run.path): run.path.name for run, _ in runs}, n_eps)
        try:
            with _stop_flag() as stop, ex:
                result = sw.run_sweep(sweep_, runs, executor=ex, evaluate=not no_evaluate,
                                      progress=live.progress(reporter.event) if live else reporter.event, should_stop=stop, fsync=fsync, log=_say)
        finally:
            reporter.close()
            for b in built.values():
                b.close()
        for run, _ in runs if live is not None else ():
            live.finish(run)
        _print_sweep(result, json_out)
        raise typer.Exit(EXIT_OF_STATUS[result.status])


def _sweep_dry_run(cells, resolved, sets, seed, backend, episodes: int, root_seed: int, json_out: bool) -> int:
    """``sweep --dry-run``: every cell checked as the sweep would, then the plan printed; nothing written."""
    from kickctl import sweep as sw

    built = sw.backends_for(resolved)
    try:
        sw.check_cells(cells, resolved, built)
    finally:
        for b in built.values():
            b.close()
    rows = [{"cell": c.name, "regimen": c.regimen, "grid": {k: v for k, v in c.grid},
             "overrides": c.overrides(sets, seed, backend), "backend": r.regimen.backend,
             "budget": r.regimen.budget, "planned_trials": r.regimen.budget * episodes}
            for c, r in zip(cells, resolved)]
    _print_sweep_plan(rows, episodes, root_seed, json_out)
    return EXIT_OK
