"""A study's cells, and running them: run, resume or reuse its sweep folder by fingerprint."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

from kickctl import sweeps as sw
from kickctl.runs import Run

__all__ = ["Cell", "Study", "StudyResult", "run_study", "run_initialised"]


@dataclass(frozen=True)
class Cell:
    """A regimen file with overrides (``KEY``, value as YAML text, applied as ``--set``), and a name.

    The name is the cell's run directory in the sweep folder (default: the regimen's stem and
    the overrides, as ``kickctl sweep`` names its cells)."""

    regimen: str
    overrides: tuple[tuple[str, str], ...] = ()
    name: str | None = None

    def __post_init__(self):
        items = self.overrides.items() if isinstance(self.overrides, Mapping) else self.overrides
        object.__setattr__(self, "overrides", tuple((str(k), str(v)) for k, v in items))
        object.__setattr__(self, "regimen", str(self.regimen))


@dataclass(frozen=True)
class Study:
    """Cells x root seed x episodes (+ backend, checkpoints of the learning curves).

    ``checkpoints``: trial counts for every cell's curves, or a mapping cell name -> trial counts
    (cells not in it get none); empty, no curves. ``sets``: ``--set`` items every cell gets before its
    own overrides (``sweep.json``'s ``sets``)."""

    cells: tuple[Cell, ...]
    seed: int
    episodes: int
    backend: str | None = None
    checkpoints: tuple[int, ...] | Mapping[str, Sequence[int]] = ()
    evaluate: bool = True
    sets: tuple[str, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "cells", tuple(self.cells))
        object.__setattr__(self, "sets", tuple(self.sets))
        names = [c.name for c in self.sweep_cells()]
        if len(set(names)) != len(names):
            raise ValueError(f"two cells of the study share a name: {sorted(n for n in names if names.count(n) > 1)}")

    def sweep_cells(self) -> list[sw.Cell]:
        out = []
        for i, c in enumerate(self.cells):
            name = c.name or sw.cell_name(i, c.regimen, c.overrides)
            out.append(sw.Cell(name, c.regimen, c.overrides))
        return out

    def checkpoints_of(self, name: str) -> tuple[int, ...]:
        at = self.checkpoints.get(name, ()) if isinstance(self.checkpoints, Mapping) else self.checkpoints
        return tuple(sorted(set(int(t) for t in at)))

    def resolved(self):
        """Every cell's resolved regimen (RegimenError naming every problem at once)."""
        return sw.resolve_cells(self.sweep_cells(), self.sets, self.seed, self.backend)

    def grid(self) -> list[tuple[str, list[str]]]:
        """Every key the cells override, with the values they give it (``sweep.json``'s ``grid``)."""
        grid: dict[str, list[str]] = {}
        for c in self.cells:
            for k, v in c.overrides:
                if v not in grid.setdefault(k, []):
                    grid[k].append(v)
        return list(grid.items())

    def fingerprint(self, resolved=None) -> dict:
        cells = self.sweep_cells()
        return sw.fingerprint_of([c.name for c in cells], self.resolved() if resolved is None else resolved,
                                 seed=self.seed, episodes=self.episodes, backend=self.backend)


@dataclass
class StudyResult:
    """How :func:`run_study` ended: the sweep, ``how`` (ran | resumed | reused) and its status."""

    sweep: sw.Sweep
    how: str
    status: str
    curves: int = 0

    @property
    def path(self) -> Path:
        return self.sweep.path

    def table(self):
        from kickctl.study.table import ResultTable

        return ResultTable.from_sweep(self.sweep.path)


def run_study(study: Study, out: Path | str, name: str, *, jobs: int = 1, executor: str = "local",
              log: Callable[[str], None] | None = None, progress=None,
              should_stop: Callable[[], bool] | None = None) -> StudyResult:
    """Make sure ``out/name`` holds ``study``'s sweep, finished, evaluated, with its curves.

    A folder that is not there is made and run; one that is there is reused (finished: completed,
    or failed, its failed episodes kept as results) or resumed (stopped, crashed) only if its recorded
    fingerprint is the study's: otherwise :class:`kickctl.sweeps.FingerprintMismatch` names each
    difference and nothing is touched. Cells not yet evaluated are evaluated, curves lacking written.
    """
    from kickctl.executors import make_executor
    from kickctl.regimen import load_regimen
    from kickctl.training import evaluate_jobs, evaluation_jobs

    cells = study.sweep_cells()
    resolved = study.resolved()
    wanted = study.fingerprint(resolved)
    path = Path(out) / name
    built: dict = {}
    if (path / sw.SWEEP_JSON).exists():
        sweep = sw.open_sweep(path)
        sw.check_fingerprint(sweep, wanted)
        done = sweep.status() in ("completed", "failed")
        runs = [] if done else sw.resume_sweep(sweep, fingerprint=wanted)
        how = "reused" if done else "resumed"
    else:
        built = sw.backends_for(resolved)
        try:
            sw.check_cells(cells, resolved, built)
        except BaseException:
            for b in built.values():
                b.close()
            raise
        sweep, runs = sw.create_sweep(out, name, cells, resolved, sets=study.sets, seed=study.seed,
                                      episodes=study.episodes, backend=study.backend, grid=study.grid(),
                                      executor=executor, jobs=jobs, backends=built)
        how = "ran"
    ex = make_executor(executor, jobs=jobs, lend=built)
    n_curves = 0
    try:
        with ex:
            evaluated = all(c.get("evaluated") for c in sweep.record["cells"]) or not study.evaluate
            if runs or sweep.status() not in ("completed", "failed") or not evaluated:
                sw.run_sweep(sweep, runs, executor=ex, evaluate=study.evaluate, log=log, progress=progress,
                             should_stop=should_stop)
            jobs_ = []
            for c in sweep.record["cells"]:
                at = study.checkpoints_of(c["name"])
                run = sweep.cell_run(c)
                todo = run.lacking_curve(at) if at and run.status() == "completed" else []
                if todo:
                    jobs_ += evaluation_jobs(run, load_regimen(run.regimen_yaml), episodes=todo, at=at)
            n_curves = len(evaluate_jobs(ex, jobs_, log=log)) if jobs_ else 0
    finally:
        for b in built.values():
            b.close()
    if how != "reused" or n_curves:
        for c in sweep.record["cells"]:
            Run.open(sweep.path / c["run"]).write_summary()
    return StudyResult(sweep, how, sweep.status(), n_curves)


def run_initialised(out: Path | str, name: str, cell: Cell, *, source: Path | str, seed: int, episodes: int,
                    jobs: int = 1, log: Callable[[str], None] | None = None) -> Run:
    """Make sure ``out/name`` holds ``cell``'s run started from the finished run at ``source``
    (``kickctl train --init-from``), trained and evaluated: made and run; or resumed or reused, only
    if its resolved regimen, seed and episodes are the ones asked for (else
    :class:`kickctl.sweeps.FingerprintMismatch` names what differs and nothing is touched).

    A run on the hardware backend names its cell in ``cell``'s overrides
    (``backend_options.bridge``), and takes one episode at a time: the cell is one robot.
    """
    from kickctl import api, training
    from kickctl.executors import make_executor
    from kickctl.regimen import load_regimen, resolve_regimen

    overrides = [f"{k}={v}" for k, v in cell.overrides]
    res = resolve_regimen(cell.regimen, overrides + [f"seed={seed}"])
    path = Path(out) / name
    jobs = 1 if res.regimen.backend == "hardware" else jobs
    if (path / "run.json").exists():
        run = Run.open(path)
        had = load_regimen(run.regimen_yaml).model_dump(mode="json")
        diff = sw.fingerprint_diff(
            sw.fingerprint_of([name], [had], seed=seed, episodes=run.episodes(), backend=None),
            sw.fingerprint_of([name], [res], seed=seed, episodes=episodes, backend=None))
        if diff:
            raise sw.FingerprintMismatch(path, diff)
        run = api.resume_run(path, jobs=jobs).run
    else:
        run = api.train(cell.regimen, sets=overrides, seed=seed, episodes=episodes, out=out, name=name, jobs=jobs,
                        init_from=source).run
    todo = [i for i in range(run.episodes()) if run.evaluation(i) is None]
    if todo:
        with make_executor("local", jobs=jobs) as ex:
            training.evaluate_jobs(ex, training.evaluation_jobs(run, res.regimen, episodes=todo), log=log)
    return run
