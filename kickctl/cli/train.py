"""``kickctl train``: a regimen's episodes written to a run directory (or ``--resume`` one), and ``--dry-run``.

What a call trains, fresh or resumed, is :func:`kickctl.training.plan_new` /
:func:`~kickctl.training.plan_resume`; here are the argument checks, the backend and executor
set-up and the printing.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import (EXIT_FAILED, EXIT_OF_STATUS, EXIT_OK, CliError, _backend, _check_backend_flag,
                                _errors, _executor, _learners_available, _live_mlflow, _out, _say, _stop_flag, app)
from kickctl.cli.options import (Address, Executor, Fsync, Jobs, JsonResult, Mlflow, Sets, backend_option,
                                 name_option, out_option)
from kickctl.cli.progress import Reporter
from kickctl.cli.tables import _print_dry_run, _print_train_result
from kickctl.regimen import check_against_backend
from kickctl.training import BackendSpec

#: the options train and sweep share, in a run's words
Backend, Out, Name = backend_option("the regimen's"), out_option("runs"), name_option("Run")


@app.command()
def train(
    regimen: Annotated[Optional[Path], typer.Argument(help="Regimen YAML file (not with --resume).")] = None,
    backend: Backend = None,
    seed: Annotated[Optional[int], typer.Option(help="Root seed; episodes get SeedSequence(seed).spawn(n).")] = None,
    episodes: Annotated[int, typer.Option(min=1, help="Independent trainings from scratch.")] = 1,
    jobs: Jobs = None,
    executor: Executor = "local",
    address: Address = None,
    out: Out = Path("runs"),
    name: Name = None,
    set_: Sets = None,
    resume: Annotated[Optional[Path], typer.Option(help="Continue a killed or interrupted run.")] = None,
    init_from: Annotated[Optional[Path], typer.Option("--init-from", metavar="RUN", help="Start every episode from what RUN's matching episode (else its episode 0) learned, same task and h space: a GP first stage takes its trials as another world's experiences, an LWR one learns where to aim its model.")] = None,
    bridge: Annotated[Optional[str], typer.Option(help="Hardware bridge address, tcp://HOST:PORT (default: the regimen's backend_options.bridge, else tcp://127.0.0.1:47300). A bridge with a token needs --set backend_options.token_file=FILE or $KICKCTL_BRIDGE_TOKEN.")] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Hardware: check every demonstration against the safety envelope, move nothing.")] = False,
    json_out: JsonResult = False,
    figures: Annotated[bool, typer.Option(help="Draw the run's figures at the end.")] = True,
    mlflow: Mlflow = None,
    fsync: Fsync = True,
) -> None:
    """Train a regimen: episodes of learning from scratch, written to a run directory."""
    from kickctl import training
    from kickctl.executors import InProcess

    with _errors():
        live = _live_mlflow(mlflow)
        plan = _plan(regimen, resume, seed=seed, backend=backend, name=name, sets=set_, episodes=episodes,
                     init_from=init_from, bridge=bridge, dry_run=dry_run)
        resolved, entropy, n_episodes = plan.resolved, plan.entropy, plan.episodes
        reg = resolved.regimen
        if bridge is not None and reg.backend != "hardware":
            raise CliError(f"--bridge is the hardware backend's; this run is on the {reg.backend} backend "
                           "(add --backend hardware, or drop --bridge)")
        _learners_available(reg)
        ex = _executor(executor, jobs, address, {reg.backend})
        spec = BackendSpec.of(reg, **({"bridge": bridge} if resume is not None and bridge else {}))
        be = _backend(spec)
        try:
            check_against_backend(resolved, be)
            if init_from is not None and dry_run:
                raise CliError("--dry-run checks the demonstrations of a run from scratch; with --init-from the "
                               "first kicks are the other run's model's, checked as they are sent")
            init = training.prepare_init(init_from, resolved, be, episodes=n_episodes) if init_from else None
            if dry_run:
                raise typer.Exit(_dry_run(reg, be, training.seeds_for(entropy, n_episodes), json_out))
            if resume is not None:
                run = plan.resumption.run
                training.take_over(plan.resumption)
            else:
                run = training.create_run(resolved, out=out, name=name, episodes=n_episodes,
                                          regimen_file=str(regimen), overrides=list(plan.overrides),
                                          backend_description=be.describe(), jobs=ex.workers, init=init)
            _say(f"run {run.path}: {reg.task} task on the {reg.backend} backend, {n_episodes} episode(s), seed {entropy}"
                 + (f", initialised from {init.source}" if init_from else ""))
            if isinstance(ex, InProcess):
                ex = InProcess({spec: be})  # the backend built for the checks trains too
            else:
                be.close()  # the workers build their own
            reporter = Reporter(list(range(n_episodes)), reg.budget)
            progress = lambda kind, key, p: reporter.event(kind, key[1], p)  # noqa: E731
            try:
                with _stop_flag() as stop, ex:
                    result = training.train_run(run, reg, executor=ex,
                                                progress=live.progress(progress) if live else progress,
                                                should_stop=stop, fsync=fsync, backend=spec)
            finally:
                reporter.close()
        finally:
            be.close()
        figs: list[Path] = []
        if figures and any((s.get("trials_total") or 0) > 0 for s in result.summaries.values()):
            try:
                from kickctl.plots import run_figures

                figs = run_figures(run)
            except Exception as e:  # a figure is never worth losing a run over
                _say(f"warning: could not draw figures: {type(e).__name__}: {e}")
        if live is not None:
            live.finish(run)
        if json_out:
            _out(json.dumps({"run": str(run.path), "status": result.status, "figures": [str(f) for f in figs],
                             "episodes": result.summary["episodes"]}, indent=2))
        else:
            _print_train_result(run, result.status, result.summaries, figs)
        raise typer.Exit(EXIT_OF_STATUS[result.status])


def _plan(regimen, resume, *, seed, backend, name, sets, episodes, init_from, bridge, dry_run):
    """What this call trains (:func:`kickctl.training.plan_new` / :func:`~kickctl.training.plan_resume`),
    once the flags are checked against it: a resumed run keeps its own settings."""
    from kickctl import training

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
        plan = training.plan_resume(resume, completed_too=dry_run)
        if plan.resolved is None:
            _out(f"run {plan.resumption.run.path} is already completed; nothing to resume")
            raise typer.Exit(EXIT_OK)
    else:
        if regimen is None:
            raise CliError("missing REGIMEN (a regimen YAML file), or --resume RUN")
        _check_backend_flag(backend)
        plan = training.plan_new(regimen, sets or [], episodes=episodes, seed=seed, backend=backend,
                                 bridge=bridge)
    return plan


def _dry_run(reg, be, seeds, json_out: bool) -> int:
    from kickctl.training import dry_run

    try:
        rows = dry_run(reg, be, seeds)
    except TypeError:
        raise CliError(f"--dry-run needs a backend with a safety envelope (hardware); {reg.backend} has none") from None
    return EXIT_OK if _print_dry_run(rows, json_out) else EXIT_FAILED
