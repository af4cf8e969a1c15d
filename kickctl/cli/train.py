"""``kickctl train``: a regimen's episodes written to a run directory (or ``--resume`` one), and ``--dry-run``.

The training is :func:`kickctl.train` / :func:`kickctl.resume` (:mod:`kickctl.api`); here are the
checks of the flags that do not go together, the progress display and the printing.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import (EXIT_FAILED, EXIT_OF_STATUS, EXIT_OK, CliError, _errors, _live_mlflow, _out, _say,
                                _stop_flag, app)
from kickctl.cli.options import (Address, Executor, Fsync, Jobs, JsonResult, Mlflow, Sets, backend_option,
                                 name_option, out_option)
from kickctl.cli.progress import Reporter, stage_units
from kickctl.cli.tables import _print_dry_run, _print_train_result

#: the options train and sweep share, in a run's words
Backend, Out, Name = backend_option("the regimen's"), out_option("runs"), name_option("Run")


@app.command()
def train(
    regimen: Annotated[Optional[Path], typer.Argument(help="Regimen YAML file (not with --resume).")] = None,
    backend: Backend = None,
    seed: Annotated[Optional[int], typer.Option(help="Root seed; the episodes' seeds are spawned from it (numpy SeedSequence.spawn).")] = None,
    episodes: Annotated[int, typer.Option(min=1, help="Independent trainings from scratch.")] = 1,
    jobs: Jobs = None,
    executor: Executor = "local",
    address: Address = None,
    out: Out = Path("runs"),
    name: Name = None,
    set_: Sets = None,
    resume: Annotated[Optional[Path], typer.Option(help="Continue a killed or interrupted run.")] = None,
    init_from: Annotated[Optional[Path], typer.Option("--init-from", metavar="RUN", help="Start every episode from what RUN's matching episode (else its episode 0) learned, same task and h space: a GP first stage takes its trials as another world's experiences, an LWR one learns where to aim its model.")] = None,
    bridge: Annotated[Optional[str], typer.Option(help="Hardware bridge address, tcp://HOST:PORT (default: the regimen's backend_options.bridge, else tcp://127.0.0.1:47300). A bridge with a token: see above.")] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Hardware: check every demonstration against the safety envelope, move nothing.")] = False,
    json_out: JsonResult = False,
    figures: Annotated[bool, typer.Option(help="Draw the run's figures at the end.")] = True,
    mlflow: Mlflow = None,
    fsync: Fsync = True,
) -> None:
    """Train a regimen: episodes of learning from scratch, written to a run directory.

    A hardware bridge started with a token needs it too: --set backend_options.token_file=FILE
    (a file only you can read) or $KICKCTL_BRIDGE_TOKEN.
    """
    from kickctl import api

    with _errors():
        live = _live_mlflow(mlflow)
        _check_flags(regimen, resume, seed=seed, backend=backend, name=name, sets=set_, episodes=episodes,
                     init_from=init_from, dry_run=dry_run)
        if dry_run:
            rows = api.dry_run(regimen, resume=resume, backend=backend, seed=seed, episodes=episodes, sets=set_ or [],
                               bridge=bridge, jobs=jobs, executor=executor, address=address)
            raise typer.Exit(EXIT_OK if _print_dry_run(rows, json_out) else EXIT_FAILED)
        reporter = None

        def started(run, reg) -> None:
            nonlocal reporter
            reporter = Reporter(list(range(run.episodes())), reg.budget, units=stage_units([reg]))

        def progress(kind, key, payload) -> None:
            reporter.event(kind, key[1], payload)

        options = dict(jobs=jobs, executor=executor, address=address, bridge=bridge, fsync=fsync, figures=figures,
                       progress=live.progress(progress) if live else progress, should_stop=_stop_flag(), log=_say,
                       on_start=started)
        try:
            if resume is not None:
                result = api.resume_run(resume, **options)
            else:
                result = api.train(regimen, backend=backend, seed=seed, episodes=episodes, sets=set_ or [], out=out,
                                   name=name, init_from=init_from, **options)
        finally:
            if reporter is not None:
                reporter.close()
        run = result.run
        if result.extra.get("already_completed"):
            _out(f"run {run.path} is already completed; nothing to resume")
            raise typer.Exit(EXIT_OK)
        figs = result.extra.get("figures", [])
        if live is not None:
            live.finish(run)
        if json_out:
            _out(json.dumps({"run": str(run.path), "status": result.status, "figures": [str(f) for f in figs],
                             "episodes": result.summary["episodes"]}, indent=2))
        else:
            _print_train_result(run, result.status, result.summaries, figs)
        raise typer.Exit(EXIT_OF_STATUS[result.status])


def _check_flags(regimen, resume, *, seed, backend, name, sets, episodes, init_from, dry_run) -> None:
    """The flags that do not go together (a resumed run keeps its own settings)."""
    if resume is not None:
        if regimen is not None:
            raise CliError("give a REGIMEN or --resume RUN, not both")
        # --bridge is only where to reach the cell (it may have moved); it changes no result
        clash = [o for o, v in (("--seed", seed), ("--backend", backend), ("--name", name)) if v is not None]
        if sets:
            clash.append("--set")
        if episodes != 1:
            clash.append("--episodes")
        if init_from is not None:
            clash.append("--init-from")
        if clash:
            raise CliError(f"{', '.join(clash)} cannot change a run being resumed (it keeps its own settings)")
    elif regimen is None:
        raise CliError("missing REGIMEN (a regimen YAML file), or --resume RUN")
    if init_from is not None and dry_run:
        raise CliError("--dry-run checks the demonstrations of a run from scratch; with --init-from the "
                       "first kicks are the other run's model's, checked as they are sent")
