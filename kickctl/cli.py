"""The kickctl command line: train, sweep, evaluate, compare-runs, validate, decompose, replay, bridge.

Results (and ``--json``) go to stdout; progress, warnings and errors to stderr.
Exit codes: 0 success, 1 a run failed, 2 bad usage or bad input, 130 interrupted.
The CLI only checks arguments, calls the library and prints: runs are trained by
:mod:`kickctl.training` (with the executors of :mod:`kickctl.executors`), grids of
runs by :mod:`kickctl.sweep`, the learning is in :mod:`kickctl.learning`, the
evaluation in :mod:`kickctl.evaluation`, the run directories in :mod:`kickctl.runs`.
"""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from kickctl.regimen import RegimenError, ResolvedRegimen, check_against_backend, dump_regimen, resolve_regimen
from kickctl.runs import Run, RunError, jsonable
from kickctl.training import BackendError, BackendSpec, build_backend, stdout_to_stderr

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
    help="Learn kicking skills from a few hundred trials: train regimens, evaluate, compare runs.",
)

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_OF_STATUS = {"completed": EXIT_OK, "failed": EXIT_FAILED, "interrupted": EXIT_INTERRUPTED}


class CliError(Exception):
    """An error to report on stderr (one line, no traceback) with an exit code."""

    def __init__(self, message: str, code: int = EXIT_USAGE):
        super().__init__(message)
        self.code = code


def _stderr_console():
    from rich.console import Console

    return Console(stderr=True, highlight=False)


def _say(msg: str) -> None:
    """One plain line on stderr (messages can hold brackets: no Rich markup here)."""
    sys.stderr.write(msg.rstrip("\n") + "\n")
    sys.stderr.flush()


def _out(msg: str = "") -> None:
    sys.stdout.write(msg + "\n")
    sys.stdout.flush()


@contextmanager
def _errors():
    """Turn the project's own errors into a message on stderr and an exit code."""
    try:
        yield
    except RegimenError as e:
        for issue in e.issues:  # file:line:col field.path: message, as compilers print, for editors to jump to
            _say(str(issue))
        raise typer.Exit(EXIT_USAGE) from None
    except RunError as e:
        _say(f"error: {e}")
        raise typer.Exit(EXIT_USAGE) from None
    except BackendError as e:
        _say(f"error: {e}")
        raise typer.Exit(EXIT_USAGE if e.usage else EXIT_FAILED) from None
    except CliError as e:
        _say(f"error: {e}")
        raise typer.Exit(e.code) from None


def _backend(spec: BackendSpec):
    """The backend ``spec`` names; a bridge that wants a token we lack (or refuses ours) fails
    here, within seconds and before anything is written, instead of being retried for ever."""
    be = build_backend(spec)
    preflight = getattr(be, "preflight", None)
    if preflight is not None:
        try:
            preflight()  # unreachable is fine: the run waits for the bridge (a signal stops it)
        except ValueError as e:  # BridgeAuthError: a missing or wrong token
            be.close()
            raise CliError(str(e)) from None
    return be


def _executor(name: str, jobs: int | None, address: str | None, backend_names):
    """The executor for ``--executor``/``--jobs``/``--address`` (checked against the backends it will run).

    ``jobs`` None: one episode at a time locally; with Ray, as many as the instance or cluster has CPUs.
    """
    from kickctl.executors import EXECUTORS, make_executor

    if name not in EXECUTORS:
        raise CliError(f"--executor must be one of {', '.join(EXECUTORS)} (got {name!r})")
    if address is not None and name != "ray":
        raise CliError("--address is for --executor ray (a Ray cluster to attach to)")
    if "hardware" in backend_names and (name == "ray" or (jobs or 1) > 1):
        raise CliError("the hardware backend drives one robot, which kicks one ball at a time: "
                       "use --executor local --jobs 1")
    if name == "ray":
        import os

        from kickctl.executors import probe_ray_address

        where = address or os.environ.get("RAY_ADDRESS") or None
        if where is not None:  # a dead cluster fails here, in seconds, before any run or sweep is made
            try:
                probe_ray_address(where)
            except ValueError as e:
                raise CliError(str(e) + ("" if address else " (from $RAY_ADDRESS)")) from None
    try:
        return make_executor(name, jobs=jobs or (1 if name == "local" else 0), address=address)
    except ImportError as e:
        raise CliError(str(e), EXIT_FAILED) from None


def _check_backend_flag(backend: str | None) -> None:
    """``--backend NAME`` named in its own words (not as the ``--set backend`` it becomes)."""
    from kickctl.backends import BACKENDS

    if backend is not None and backend not in BACKENDS:
        names = ["pybullet"] + [b for b in BACKENDS if b != "pybullet"]  # the default first, as --help has it
        raise CliError(f"--backend must be one of {', '.join(names)} (got {backend!r})")


def _learners_available(reg) -> None:
    """Exit 1 with one line if a learner the regimen asks for needs a package this machine lacks
    (the regimen is right; the environment lacks an optional extra, as for a backend not installed)."""
    from kickctl.learning.learners import check_available

    try:
        check_available(reg)
    except ImportError as e:
        raise CliError(str(e), EXIT_FAILED) from None


# ---------------------------------------------------------------------------
# progress display
# ---------------------------------------------------------------------------

class Reporter:
    """Progress of episodes: a Rich progress bar per episode on a terminal, plain lines otherwise.

    ``labels`` is a list of episode numbers (shown as ``episode NNN``) or a mapping
    from any key to the label shown; :meth:`event` takes
    :data:`kickctl.training.Progress` events whose key is one of them.
    """

    def __init__(self, labels, budget: int, *, tty: bool | None = None, every: int = 50):
        if not isinstance(labels, dict):
            labels = {ep: f"episode {ep:03d}" for ep in labels}
        self.console = _stderr_console()
        self.tty = self.console.is_terminal if tty is None else tty
        self.every = every
        self.labels = labels
        self.state: dict[tuple[str, int], dict] = {}
        self.progress = None
        self.tasks: dict[tuple[str, int], Any] = {}
        width = max((len(v) for v in labels.values()), default=3)
        if self.tty:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.progress = Progress(
                TextColumn("{task.fields[ep]:>" + str(width) + "}"), TextColumn("{task.fields[stage]:<12}"),
                BarColumn(), MofNCompleteColumn(), TextColumn("error {task.fields[err]}"),
                TimeElapsedColumn(), console=self.console, transient=False)
            self.progress.start()
        for key, label in labels.items():
            self.state[key] = {"stage": "", "trials": 0, "error": None}
            if self.progress is not None:
                self.tasks[key] = self.progress.add_task("", total=budget, ep=label, stage="", err="-")

    def event(self, kind: str, key, payload) -> None:
        if key not in self.state:
            return
        if kind == "resumed":
            self.resumed(key, payload)
        elif kind == "trial":
            self.update(key, payload["stage"], payload["trials"], payload["error"])
        elif kind == "finished":
            self.finished(key, payload)

    def resumed(self, key, trials: int) -> None:
        self.state[key]["trials"] = trials
        if self.progress is not None:
            self.progress.update(self.tasks[key], completed=trials)
        elif trials:
            _say(f"{self.labels[key]}: resuming after {trials} logged trials")

    def update(self, key, stage: str, trials: int, error: float | None) -> None:
        st = self.state[key]
        changed = stage != st["stage"]
        crossed = trials // self.every != st["trials"] // self.every
        st.update(stage=stage, trials=trials, error=error)
        err = "-" if error is None else f"{error:.3g}"
        if self.progress is not None:
            self.progress.update(self.tasks[key], completed=trials, stage=stage, err=err)
        elif changed or crossed:
            _say(f"{self.labels[key]}: stage {stage}, {trials} trials, error {err}")

    def finished(self, key, summary: dict) -> None:
        if self.progress is not None:
            n = summary.get("trials_total") or self.state[key]["trials"]
            self.progress.update(self.tasks[key], stage=summary.get("status", ""), total=max(n, 1), completed=n)
        line = (f"{self.labels[key]}: {summary.get('status')}, {summary.get('trials_total', '?')} trials"
                + (f" ({summary.get('demonstrations')} demonstrations)" if "demonstrations" in summary else "")
                + (f": {summary['error']}" if summary.get("error") else ""))
        if self.progress is not None:
            self.progress.console.print(line, markup=False, highlight=False)
        else:
            _say(line)

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
            self.progress = None


def _stop_flag():
    from kickctl.training import StopFlag

    return StopFlag(on_signal=lambda name: _say(
        f"{name}: stopping (a trial under way is finished and logged first; the run is kept; --resume continues it)"))


# ---------------------------------------------------------------------------
# train
# ---------------------------------------------------------------------------

@app.command()
def train(
    regimen: Annotated[Optional[Path], typer.Argument(help="Regimen YAML file (not with --resume).")] = None,
    backend: Annotated[Optional[str], typer.Option(help="pybullet | analytic | hardware (default: the regimen's).")] = None,
    seed: Annotated[Optional[int], typer.Option(help="Root seed; episodes get SeedSequence(seed).spawn(n).")] = None,
    episodes: Annotated[int, typer.Option(min=1, help="Independent trainings from scratch.")] = 1,
    jobs: Annotated[Optional[int], typer.Option(min=1, help="Episodes at once (results do not depend on it); default 1, with --executor ray the CPUs of the instance or cluster.")] = None,
    executor: Annotated[str, typer.Option(help="local (this machine) | ray (a Ray cluster, see --address).")] = "local",
    address: Annotated[Optional[str], typer.Option(help="Ray cluster to attach to (default: RAY_ADDRESS, else a local instance).")] = None,
    out: Annotated[Path, typer.Option(help="Folder that holds runs.")] = Path("runs"),
    name: Annotated[Optional[str], typer.Option(help="Run name (default: timestamp + random suffix).")] = None,
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="Override: dotted.key=YAML value (repeatable).")] = None,
    resume: Annotated[Optional[Path], typer.Option(help="Continue a killed or interrupted run.")] = None,
    init_from: Annotated[Optional[Path], typer.Option("--init-from", metavar="RUN", help="Start every episode from the model of RUN's matching episode (else its episode 0), same task and h space: this run learns where to aim it.")] = None,
    bridge: Annotated[Optional[str], typer.Option(help="Hardware bridge address, tcp://HOST:PORT (default: the regimen's backend_options.bridge, else tcp://127.0.0.1:47300). A bridge with a token needs --set backend_options.token_file=FILE or $KICKCTL_BRIDGE_TOKEN.")] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Hardware: check every demonstration against the safety envelope, move nothing.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the result as JSON on stdout.")] = False,
    figures: Annotated[bool, typer.Option(help="Draw the run's figures at the end.")] = True,
    mlflow: Annotated[Optional[str], typer.Option("--mlflow", metavar="URI", help="Also log to this MLflow tracking server as it goes (as kickctl export mlflow; experiment: MLFLOW_EXPERIMENT_NAME, else kickctl).")] = None,
    fsync: Annotated[bool, typer.Option(hidden=True, help="fsync trials.jsonl after every trial.")] = True,
) -> None:
    """Train a regimen: episodes of learning from scratch, written to a run directory."""
    from kickctl import training
    from kickctl.executors import InProcess

    with _errors():
        live = _live_mlflow(mlflow)
        overrides = list(set_ or [])
        if resume is not None:
            if regimen is not None:
                raise CliError("give a REGIMEN or --resume RUN, not both")
            # --bridge is only where to reach the cell (it may have moved); it changes no result
            clash = [o for o, v in (("--seed", seed), ("--backend", backend), ("--name", name)) if v is not None]
            if set_:
                clash.append("--set")
            if episodes != 1:
                clash.append("--episodes")
            if init_from is not None:
                clash.append("--init-from")
            if clash:
                raise CliError(f"{', '.join(clash)} cannot change a run being resumed (it keeps its own settings)")
            res = training.prepare_resume(resume)
            if res.completed and not dry_run:
                _out(f"run {res.run.path} is already completed; nothing to resume")
                raise typer.Exit(EXIT_OK)
            resolved = res.resolved or resolve_regimen(res.run.regimen_yaml)
            entropy, n_episodes = int(res.info["seed_entropy"]), int(res.info["episodes"])
        else:
            if regimen is None:
                raise CliError("missing REGIMEN (a regimen YAML file), or --resume RUN")
            _check_backend_flag(backend)
            if seed is not None:
                overrides.append(f"seed={seed}")
            if backend is not None:
                overrides.append(f"backend={backend}")
            if bridge is not None:
                overrides.append(f"backend_options.bridge={json.dumps(bridge)}")
            resolved = resolve_regimen(regimen, overrides)
            entropy, n_episodes = resolved.regimen.seed, episodes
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
                run = res.run
                training.take_over(res)
            else:
                run = training.create_run(resolved, out=out, name=name, episodes=n_episodes,
                                          regimen_file=str(regimen), overrides=overrides,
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


def _print_train_result(run: Run, status: str, summaries: dict[int, dict], figs: list[Path]) -> None:
    n = len(summaries)
    conv = sum(1 for s in summaries.values() if s.get("converged"))
    trials = [s.get("trials_total") for s in summaries.values() if s.get("trials_total") is not None]
    _out(f"run      {run.path}")
    _out(f"status   {status}: {n} episode(s), {conv} converged"
         + (f", trials {min(trials)}-{max(trials)}" if len(set(trials)) > 1 else f", {trials[0]} trials each" if len(trials) > 1 else (f", {trials[0]} trials" if trials else "")))
    for s in summaries.values():
        if s.get("error"):
            _out(f"episode {s.get('episode', '?'):03d} failed: {s['error']}")
    for f in figs:
        _out(f"figure   {f}")
    if status == "interrupted":
        _out(f"resume   kickctl train --resume {run.path}")


def _dry_run(reg, be, seeds, json_out: bool) -> int:
    from kickctl.training import dry_run

    try:
        rows = dry_run(reg, be, seeds)
    except TypeError:
        raise CliError(f"--dry-run needs a backend with a safety envelope (hardware); {reg.backend} has none") from None
    ok = all(r["ok"] for r in rows)
    if json_out:
        _out(json.dumps({"ok": ok, "trajectories": rows}, indent=2))
    else:
        _out(f"{'ep':>3} {'stage':<12} {'ok':<4} {'reason':<30} h")
        for r in rows:
            _out(f"{r['episode']:>3} {r['stage_name']:<12} {'yes' if r['ok'] else 'NO':<4} "
                 f"{(r['reason'] or ''):<30} {' '.join(f'{v:.4g}' for v in r['h'])}")
        _out(f"{sum(r['ok'] for r in rows)}/{len(rows)} demonstration trajectories pass; nothing was moved")
    return EXIT_OK if ok else EXIT_FAILED


# ---------------------------------------------------------------------------
# sweep
# ---------------------------------------------------------------------------

class SweepReporter:
    """Progress of a sweep: a bar per cell (episodes finished) on a terminal, a line per finished
    episode otherwise."""

    def __init__(self, cells: dict[str, str], episodes: int, *, tty: bool | None = None):
        self.console = _stderr_console()
        self.tty = self.console.is_terminal if tty is None else tty
        self.cells = cells  # run path -> cell name
        self.done: dict[str, int] = {p: 0 for p in cells}
        self.trials: dict[tuple[str, int], int] = {}
        self.progress = None
        self.tasks: dict[str, Any] = {}
        if self.tty:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            width = max((len(c) for c in cells.values()), default=4)
            self.progress = Progress(TextColumn("{task.fields[cell]:<" + str(width) + "}"), BarColumn(),
                                     MofNCompleteColumn(), TextColumn("episodes, {task.fields[trials]} trials"),
                                     TimeElapsedColumn(), console=self.console, transient=False)
            self.progress.start()
            for path, cell in cells.items():
                self.tasks[path] = self.progress.add_task("", total=episodes, cell=cell, trials=0)

    def event(self, kind: str, key, payload) -> None:
        path, ep = key
        if path not in self.cells:
            return
        if kind in ("resumed", "trial"):
            self.trials[key] = payload if kind == "resumed" else payload["trials"]
        elif kind == "finished":
            self.done[path] += 1
            self.trials[key] = payload.get("trials_total") or self.trials.get(key, 0)
            if self.progress is None:
                _say(f"{self.cells[path]} episode {ep:03d}: {payload.get('status')}, "
                     f"{payload.get('trials_total', '?')} trials" + (f": {payload['error']}" if payload.get("error") else ""))
        if self.progress is not None:
            total = sum(t for (p, _), t in self.trials.items() if p == path)
            self.progress.update(self.tasks[path], completed=self.done[path], trials=total)

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
            self.progress = None


@app.command()
def sweep(
    regimens: Annotated[Optional[list[Path]], typer.Argument(metavar="REGIMEN...", help="Regimen YAML files (not with --resume).")] = None,
    grid: Annotated[Optional[list[str]], typer.Option("--grid", help="KEY=V1,V2,...: one cell per value, crossed with the other --grid keys and the regimens (repeatable).")] = None,
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="Override for every cell: dotted.key=YAML value (repeatable).")] = None,
    episodes: Annotated[Optional[int], typer.Option(min=1, help="Episodes of every cell (required, but with --resume).")] = None,
    seed: Annotated[Optional[int], typer.Option(help="Root seed of every cell (default: the regimens' own, which must agree).")] = None,
    backend: Annotated[Optional[str], typer.Option(help="pybullet | analytic | hardware (default: each regimen's).")] = None,
    executor: Annotated[str, typer.Option(help="local (this machine) | ray (a Ray cluster, see --address).")] = "local",
    jobs: Annotated[Optional[int], typer.Option(min=1, help="Episodes at once (results do not depend on it); default 1, with --executor ray the CPUs of the instance or cluster.")] = None,
    address: Annotated[Optional[str], typer.Option(help="Ray cluster to attach to (default: RAY_ADDRESS, else a local instance).")] = None,
    out: Annotated[Path, typer.Option(help="Folder that holds sweeps.")] = Path("runs"),
    name: Annotated[Optional[str], typer.Option(help="Sweep name (default: timestamp + random suffix).")] = None,
    no_evaluate: Annotated[bool, typer.Option("--no-evaluate", help="Do not evaluate the cells after training.")] = False,
    resume: Annotated[Optional[Path], typer.Option(help="Finish a killed or interrupted sweep.")] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="List the cells, their overrides, the episodes and the planned trial budget (every cell checked); write nothing, train nothing.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the result as JSON on stdout.")] = False,
    mlflow: Annotated[Optional[str], typer.Option("--mlflow", metavar="URI", help="Also log to this MLflow tracking server as it goes (as kickctl export mlflow; experiment: MLFLOW_EXPERIMENT_NAME, else kickctl).")] = None,
    fsync: Annotated[bool, typer.Option(hidden=True, help="fsync trials.jsonl after every trial.")] = True,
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
    total = sum(r["planned_trials"] for r in rows)
    if json_out:
        _out(json.dumps({"dry_run": True, "seed": root_seed, "episodes": episodes, "cells": rows,
                         "planned_trials": total}, indent=2))
        return EXIT_OK
    width = max(len(r["cell"]) for r in rows)
    _out(f"{len(rows)} cell(s) x {episodes} episode(s), seed {root_seed}; nothing was written or trained")
    _out(f"{'cell':<{width}} {'backend':<9} {'budget':>7} {'trials':>9}  overrides")
    for r in rows:
        _out(f"{r['cell']:<{width}} {r['backend']:<9} {r['budget']:>7} {r['planned_trials']:>9}  "
             + (" ".join(r["overrides"]) or "-"))
    _out(f"planned: at most {total} trials ({episodes} episode(s) per cell, each within its regimen's budget)")
    return EXIT_OK


def _print_sweep(result, json_out: bool) -> None:
    from kickctl.compare import sweep_table

    table = sweep_table(result.sweep.path)
    if json_out:
        _out(json.dumps(jsonable({"sweep": str(result.sweep.path), "status": result.status,
                                  "record": result.sweep.record, "cells": table["cells"]}), indent=2))
        return
    _out(f"sweep    {result.sweep.path}")
    # episodes evaluated in all, as on disk (a resumed sweep evaluates only what was left: maybe nothing)
    on_disk = sum(1 for c in result.sweep.record["cells"]
                  for _ in (result.sweep.path / c["run"] / "episodes").glob("*/evaluation.json"))
    _out(f"status   {result.status}: {len(table['cells'])} cell(s), {on_disk} episode(s) evaluated"
         + (f" ({result.evaluated} by this call)" if result.evaluated != on_disk else ""))
    from kickctl.compare import format_sweep

    _out(format_sweep(table))
    if result.status == "interrupted":
        _out(f"resume   kickctl sweep --resume {result.sweep.path}")


# ---------------------------------------------------------------------------
# evaluate
# ---------------------------------------------------------------------------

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
    json_out: Annotated[bool, typer.Option("--json", help="Print the result as JSON on stdout.")] = False,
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
        keys = ("n", "mean_error", "median_error", "worst_error", "success_rate", "n_infeasible", "tolerance", "mode", "seed")
        if json_out:
            _out(json.dumps({"run": str(run.path), "episodes": [
                {"episode": i, **{k: r.get(k) for k in keys},
                 "evaluation": str(run.episode_dir(i) / "evaluation.json")} for i, r in sorted(results.items())],
                "figures": [str(f) for f in figs]}, indent=2))
        else:
            _out(f"run {run.path}: {len(results)} episode(s) evaluated "
                 f"({next(iter(results.values()))['mode']}, tolerance {next(iter(results.values()))['tolerance']:g} m)")
            _out(f"{'episode':>7} {'n':>4} {'mean':>8} {'median':>8} {'worst':>8} {'success':>8} {'infeasible':>10}")
            for i, r in sorted(results.items()):
                _out(f"{i:>7} {r['n']:>4} {r['mean_error']:>8.4f} {r['median_error']:>8.4f} {r['worst_error']:>8.4f} "
                     f"{r['success_rate']:>8.1%} {r['n_infeasible']:>10}")
            for f in figs:
                _out(f"figure {f}")


def _evaluate_curves(run: Run, reg, at: list[int], conditions, mode, seed, json_out: bool) -> None:
    from kickctl.evaluation import curve_run

    be = _backend(BackendSpec.of(reg))
    try:
        curves = curve_run(run, reg, be, at, conditions=conditions, mode=mode, seed=seed, log=_say)
    finally:
        be.close()
    if not curves:
        raise CliError(f"run {run.path} has no logged trials to learn from", EXIT_FAILED)
    if json_out:
        _out(json.dumps({"run": str(run.path), "at": at, "episodes": [
            {"episode": i, "points": c["points"], "curve": str(run.episode_dir(i) / "curve.json")}
            for i, c in sorted(curves.items())]}, indent=2))
        return
    first = next(iter(curves.values()))
    _out(f"run {run.path}: learning curves of {len(curves)} episode(s) ({first['mode']}, tolerance "
         f"{first['tolerance']:g} m); * the final model")
    _out(f"{'episode':>7} {'trials':>7} {'n':>4} {'mean':>8} {'median':>8} {'worst':>8} {'success':>8}")
    for i, c in sorted(curves.items()):
        for p in c["points"]:
            if p["n"] == 0:
                _out(f"{i:>7} {p['trials']:>7} {0:>4} {'(no model yet: no feasible demonstration)':>35}")
                continue
            _out(f"{i:>7} {str(p['trials']) + ('*' if p['final'] else ' '):>7} {p['n']:>4} {p['mean_error']:>8.4f} "
                 f"{p['median_error']:>8.4f} {p['worst_error']:>8.4f} {p['success_rate']:>8.1%}")


# ---------------------------------------------------------------------------
# compare-runs
# ---------------------------------------------------------------------------

@app.command("compare-runs")
def compare_runs(
    runs: Annotated[list[Path], typer.Argument(metavar="RUN...", help="Run directories to compare, or one sweep folder (its cells).")],
    json_out: Annotated[bool, typer.Option("--json", help="Print the comparison as JSON on stdout.")] = False,
    plot: Annotated[Optional[Path], typer.Option(help="Write box plots and learning curves (a sweep over two keys: heat maps) to this image file.")] = None,
    curves: Annotated[Optional[Path], typer.Option(help="Write the runs' evaluation mean error against trials (from kickctl evaluate --at) to this image file.")] = None,
    fmt: Annotated[str, typer.Option("--format", help="text | markdown (the per-cell table and rank tests the reports use, kickctl.study).")] = "text",
) -> None:
    """Trials to learn and evaluation errors across episodes, per run, with rank tests between runs.

    Given one sweep folder, every cell in a table keyed by its grid values.
    With --curves, the median and interquartile band over episodes of each run's
    learning curve (evaluation mean error after t trials), all runs on one figure.
    """
    from kickctl.compare import compare, format_comparison, format_sweep, sweep_table
    from kickctl.sweep import SWEEP_JSON

    with _errors():
        sweeps = [p for p in runs if (p / SWEEP_JSON).is_file()]
        if sweeps and len(runs) > 1:
            raise CliError("give one sweep folder, or run directories (a sweep's cells are its run directories)")
        table = sweep_table(sweeps[0]) if sweeps else None
        opened = [Run.open(c["run"]) for c in table["cells"]] if table else [Run.open(p) for p in runs]
        result = compare(opened)
        if plot is not None:
            from kickctl.plots import comparison_figure, sweep_heatmap

            if table is not None and len(table["keys"]) == 2:
                sweep_heatmap(table, plot)
            else:
                comparison_figure(opened, plot)
            result["plot"] = str(plot)
        if curves is not None:
            from kickctl.compare import run_curves
            from kickctl.plots import curves_figure

            result["curves"] = {r.path.name: run_curves(r) for r in opened}
            if not any(result["curves"].values()):
                raise CliError("no run has learning curves: run kickctl evaluate RUN --at T1,T2,... first")
            curves_figure(opened, curves)
            result["curves_plot"] = str(curves)
        if json_out:
            _out(json.dumps(jsonable({"sweep": table, **result} if table else result), indent=2))
        elif fmt != "text":
            from kickctl.study import compare_markdown

            _out(compare_markdown(runs, fmt).rstrip("\n"))
        elif table is not None:
            _out(f"sweep {table['sweep']} ({table['status']}): {len(table['cells'])} cell(s)")
            _out(format_sweep(table))
            if "plot" in result:
                _out(f"plot {result['plot']}")
        else:
            _out(format_comparison(result))
        if "curves" in result and not json_out:
            _out("evaluation mean error (m) after t trials: median [IQR] over episodes")
            for name, rows in result["curves"].items():
                _out(f"  {name}: " + ("; ".join(f"{r['trials']}: {r['median']:.3g} [{r['q25']:.3g}, {r['q75']:.3g}]"
                                                for r in rows if r["n"]) or "no curves"))
            _out(f"curves {result['curves_plot']}")


@app.command()
def report(
    target: Annotated[Path, typer.Argument(metavar="RUN|SWEEP", help="A run directory or a sweep folder.")],
    out: Annotated[Optional[Path], typer.Option("-o", "--out", help="HTML file to write (default: report.html inside RUN|SWEEP).")] = None,
) -> None:
    """One self-contained HTML report of a run or a sweep (figures and kicks inlined; opens from disk)."""
    from kickctl.report import write_report

    with _errors():
        path = write_report(target, out, log=_say)
        _out(f"report {path} ({path.stat().st_size / 1e6:.2f} MB)")


export_app = typer.Typer(no_args_is_help=True, help="Send runs and sweeps to other tools (MLflow).")
app.add_typer(export_app, name="export")


@export_app.command("mlflow")
def export_mlflow(
    target: Annotated[Path, typer.Argument(metavar="RUN|SWEEP", help="A run directory or a sweep folder.")],
    tracking_uri: Annotated[str, typer.Option("--tracking-uri", help="MLflow tracking server, e.g. http://127.0.0.1:5000.")],
    experiment: Annotated[str, typer.Option(help="MLflow experiment (made if absent).")] = "kickctl",
    json_out: Annotated[bool, typer.Option("--json", help="Print what was exported as JSON on stdout.")] = False,
) -> None:
    """Export to MLflow: a parent run per kickctl run, a nested run per episode (idempotent: again changes nothing)."""
    from kickctl.export_mlflow import MlflowUnavailable, export

    with _errors():
        try:
            done = export(target, tracking_uri, experiment)
        except MlflowUnavailable as e:
            raise CliError(str(e), EXIT_FAILED) from None
        if json_out:
            _out(json.dumps(done, indent=2))
        else:
            _out(f"exported {done['runs']} run(s) to {tracking_uri}, experiment {experiment!r}: "
                 f"{done['runs_created']} MLflow run(s) created, {done['metric_points']} metric point(s), "
                 f"{done['artifacts']} artifact(s) ({done['seconds']:.1f} s)")


def _live_mlflow(uri: str | None):
    """``--mlflow URI``: a :class:`~kickctl.export_mlflow.LiveExport`, checked before any trial (exit 1)."""
    if uri is None:
        return None
    from kickctl.export_mlflow import LiveExport, MlflowUnavailable

    try:
        return LiveExport(uri, warn=_say)
    except MlflowUnavailable as e:
        raise CliError(str(e), EXIT_FAILED) from None


# ---------------------------------------------------------------------------
# validate, replay, bridge
# ---------------------------------------------------------------------------

@app.command()
def validate(
    regimen: Annotated[Path, typer.Argument(help="Regimen YAML file.")],
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="Override: dotted.key=YAML value (repeatable).")] = None,
    show: Annotated[bool, typer.Option("--show", help="Print the resolved regimen (YAML).")] = False,
) -> None:
    """Check a regimen file against the schema and its task; exit 2 with file:line:col messages if bad."""
    with _errors():
        resolved = resolve_regimen(regimen, list(set_ or []))
        reg = resolved.regimen
        if show:
            _out(dump_regimen(resolved).rstrip())
        else:
            _out(f"ok {regimen}: task {reg.task}, {len(reg.stages)} stage(s) "
                 f"({', '.join(s.name for s in reg.stages)}), budget {reg.budget}, backend {reg.backend}")


@app.command()
def schema(
    out: Annotated[Optional[Path], typer.Option("-o", "--out", help="Write the schema to this file (default: stdout).")] = None,
) -> None:
    """Write the JSON Schema of a regimen file, for editors (first line of a regimen:
    ``# yaml-language-server: $schema=regimen.schema.json``; see docs/regimens.md)."""
    from kickctl.regimen.editor_schema import schema_text

    with _errors():
        text = schema_text()
        if out is None:
            sys.stdout.write(text)
            return
        if out.is_dir():
            raise CliError(f"-o {out}: is a folder; expected a file to write the schema to")
        try:
            out.write_text(text)
        except OSError as e:
            raise CliError(f"cannot write {out}: {e.strerror or e}") from None
        _say(f"wrote {out}")


@app.command()
def decompose(
    regimen: Annotated[Path, typer.Argument(help="Regimen YAML file: task, backend, demonstrations, learner, "
                                                  "the goal and the practice settings to keep.")],
    out: Annotated[Path, typer.Option("-o", "--out", help="Where to write the staged regimen (YAML).")],
    probes: Annotated[Optional[int], typer.Option("--probes", help="Probe trials after the first stage's "
                                                                   "demonstrations (default 10 per dimension of "
                                                                   "the condition space: rolling 40, stand 20).")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the probes' conditions, perturbations and noise.")] = 0,
    backend: Annotated[Optional[str], typer.Option("--backend", help="Backend (default: the regimen's).")] = None,
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="Override: dotted.key=YAML value (repeatable).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the analysis as JSON.")] = False,
) -> None:
    """Probe the task, measure its sensitivities and write a staged regimen found from them (docs/decomposition.md)."""
    from kickctl import decompose as dec_mod

    with _errors():
        if probes is not None and probes < 0:
            raise CliError(f"--probes must be >= 0 (got {probes})")
        if out.exists() and out.is_dir():
            raise CliError(f"-o {out}: is a folder; expected a file to write the regimen to")
        _check_backend_flag(backend)
        overrides = list(set_ or []) + ([f"backend={backend}"] if backend else [])
        resolved = resolve_regimen(regimen, overrides)
        reg = resolved.regimen
        n = dec_mod.default_probes(reg) if probes is None else probes
        be = _backend(BackendSpec.of(reg))
        try:
            check_against_backend(resolved, be)
            try:
                result = dec_mod.decompose(reg, be, n, seed)
            except ValueError as e:
                raise CliError(f"{regimen}: {e}") from None
        finally:
            be.close()
        command = " ".join(["kickctl decompose", str(regimen), "--probes", str(n), "--seed", str(seed)]
                           + ([f"--backend {backend}"] if backend else []) + [f"--set {x}" for x in set_ or []]
                           + ["-o", str(out)])
        text = dec_mod.write_regimen(result, source=str(regimen), command=command)
        try:
            out.write_text(text)
        except OSError as e:
            raise CliError(f"cannot write {out}: {e.strerror or e}") from None
        summary = dec_mod.summary(result)
        if json_out:
            _out(json.dumps(jsonable({**summary, "out": str(out)}), indent=1))
        else:
            for line in dec_mod.format_summary(summary):
                _out(line)
            _out(f"wrote {out}")


def _compact(outcome) -> dict:
    """The outcome exactly as the trial log records it (after a JSON round trip)."""
    from kickctl.learning.episode import compact_outcome

    return json.loads(json.dumps(jsonable(compact_outcome(outcome))))


def _differences(a, b, path: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _differences(a.get(k), b.get(k), f"{path}.{k}" if path else k)
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        out = []
        for j, (x, y) in enumerate(zip(a, b)):
            out += _differences(x, y, f"{path}[{j}]")
        return out
    return [] if a == b else [path or "."]


@app.command()
def replay(
    run_dir: Annotated[Path, typer.Argument(metavar="RUN", help="A run directory.")],
    trial: Annotated[int, typer.Option(min=0, help="Trial index within the episode.")],
    episode: Annotated[int, typer.Option(min=0, help="Episode index.")] = 0,
    render: Annotated[Optional[Path], typer.Option(help="Also render the kick to this GIF file.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print logged, replayed and identical as JSON.")] = False,
    on_cell: Annotated[bool, typer.Option("--on-cell", help="A hardware run: really kick again on the robot cell (without it, replay refuses: it would move the robot).")] = False,
) -> None:
    """Re-execute one logged trial on its backend and show the replayed outcome beside the logged one.

    On a hardware run this MOVES THE ROBOT (the kick is executed on the cell again), so it
    needs --on-cell; a cell's outcome carries its own tracker noise, so it is not expected to
    be identical (exit 0 either way). On a simulator it must be identical (exit 1 if not).
    """
    import numpy as np

    from kickctl.backends.base import Renderer

    with _errors():
        run = Run.open(run_dir)
        if not 0 <= episode < run.episodes():
            raise CliError(f"run {run.path} has episodes 0..{run.episodes() - 1} (got --episode {episode})")
        records = run.trials(episode)
        rec = next((r for r in records if r.trial == trial), None)
        if rec is None:
            raise CliError(f"episode {episode} of {run.path} has trials 0..{len(records) - 1} (got --trial {trial})")
        reg = resolve_regimen(run.regimen_yaml).regimen
        on_hardware = reg.backend == "hardware"
        if on_hardware and not on_cell:
            raise CliError(f"run {run.path} is a hardware run: replaying trial {trial} executes the kick on the "
                           "robot cell again (the robot moves); give --on-cell to do that")
        if on_cell and not on_hardware:
            raise CliError(f"--on-cell is for hardware runs; run {run.path} is on the {reg.backend} backend")
        be = _backend(BackendSpec.of(reg))
        try:
            if render is not None and not isinstance(be, Renderer):
                raise CliError(f"the {reg.backend} backend cannot render (no render method); drop --render")
            x0, h = rec.x0, rec.h
            outcome = be.trial(x0, h, np.random.default_rng(list(rec.noise_seed)))
            replayed = _compact(outcome)
            gif = None
            if render is not None:
                with stdout_to_stderr():
                    be.render(x0, h, str(render))
                gif = str(render)
        finally:
            be.close()
        logged = rec.outcome
        diffs = _differences(logged, replayed)
        identical = not diffs
        if json_out:
            _out(json.dumps({"run": str(run.path), "episode": episode, "trial": trial, "kind": rec.kind,
                             "stage": rec.stage_name, "x0": rec.to_json()["x0"], "h": rec.to_json()["h"],
                             "logged": logged, "replayed": replayed, "identical": identical,
                             "differences": diffs, "render": gif}, indent=2))
        else:
            _out(f"trial {trial} of episode {episode} ({rec.kind}, stage {rec.stage_name}) "
                 f"on the {reg.backend} backend")

            def fmt(v):
                if isinstance(v, list):
                    return "[" + ", ".join("null" if x is None else f"{x:.6g}" if isinstance(x, float) else str(x) for x in v) + "]"
                return str(v)

            _out(f"{'':<16} {'logged':<40} {'replayed':<40}")
            for k in ("feasible", "reason", "contact", "reached_plane", "in_goal", "launch_velocity", "crossing"):
                mark = "" if logged.get(k) == replayed.get(k) else "  <- differs"
                _out(f"{k:<16} {fmt(logged.get(k)):<40} {fmt(replayed.get(k)):<40}{mark}")
            _out(f"identical: {'yes' if identical else 'no (' + ', '.join(diffs) + ')'}"
                 + (" -- expected on a cell: its tracker noise and its kicks are its own" if on_hardware and diffs else ""))
            if gif:
                _out(f"render {gif}")
        if not identical and not on_hardware:
            raise typer.Exit(EXIT_FAILED)


@app.command()
def bridge(
    emulate: Annotated[bool, typer.Option("--emulate", help="Serve an emulated robot cell instead of the real one.")] = False,
    host: Annotated[str, typer.Option(help="Address to listen on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port to listen on.")] = 47300,
    fault: Annotated[Optional[list[str]], typer.Option("--fault", help="Injected fault, e.g. drop-after=5, delay=0.2, estop-at=7, slow-reset=2.0 (repeatable).")] = None,
    token_file: Annotated[Optional[str], typer.Option(help="File holding the shared session token.")] = None,
    record: Annotated[Optional[str], typer.Option(help="Record the session's messages to this file.")] = None,
    tracker_noise: Annotated[bool, typer.Option("--tracker-noise/--no-tracker-noise", help="Emulate motion-capture noise.")] = True,
) -> None:
    """Serve the hardware bridge (or an emulated cell) that the hardware backend talks to."""
    with _errors():
        try:
            from kickctl.backends.hardware.emulator import serve_cli
        except ImportError as e:
            raise CliError(f"the hardware bridge is not available: {e}", EXIT_FAILED) from None
        code = serve_cli(emulate=emulate, host=host, port=port, faults=list(fault or []), token_file=token_file,
                         record=record, tracker_noise=tracker_noise)
        raise typer.Exit(int(code or 0))


def main() -> None:
    """Entry point of the ``kickctl`` script."""
    try:
        app()
    except KeyboardInterrupt:
        _say("interrupted")
        sys.exit(EXIT_INTERRUPTED)


if __name__ == "__main__":  # pragma: no cover
    main()
