"""Sweeps: regimen variants x the same seeds, as one set of runs, from its grid to its last cell (one life cycle).

A sweep's *cells* are the cross product of its regimens and the values of its
grid keys (``--grid stages.0.tolerance=0.2,0.3``). Each cell is a normal run
directory under the sweep's folder, trained with the sweep's root seed and
episode count, so a cell's trial logs are exactly those of
``kickctl train REGIMEN --set KEY=value ... --seed S --episodes N``. All the
cells' episodes go to one executor (:mod:`kickctl.executors`) at once; every
cell is then evaluated (memory frozen) unless told not to.

Layout::

    DIR/NAME/
      sweep.json      {"status", "seed", "episodes", "cells": [{"name", "regimen",
                       "overrides": {KEY: value}, "run", "status", "evaluated"}], ...}
      <cell>/         a run directory (run.json, regimen.yaml, episodes/, summary.json)

``sweep.json`` is written atomically before the first trial and again as each
cell finishes. A sweep whose driver was killed reads as ``crashed``;
:func:`resume_sweep` finishes it: completed episodes are kept, the others
continue from their logs, so the logs end up identical to an uninterrupted sweep.

The Python API's :func:`kickctl.sweep` (:func:`kickctl.api.sweep`) is made of this module's pieces.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import re
import socket
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from kickctl import stopping
from kickctl.flatten import flatten
from kickctl.record import READ_VERSIONS, TRIAL_RECORD_VERSION
from kickctl.regimen import GOAL_LOOP_FIELDS, POLICY_SEARCHES, RL_KINDS, RegimenError, RegimenIssue, check_against_backend, load_regimen, parse_set, resolve_regimen
from kickctl.runs import SWEEP_JSON, Run, RunError, Sweep, make_dir, now_iso, open_sweep
from kickctl.training import (BackendSpec, TrainResult, build_backend, create_run, evaluate_jobs, evaluation_jobs,
                              prepare_resume, take_over, train_runs)

__all__ = ["Cell", "GridError", "Sweep", "SweepResult", "parse_grid", "plan_cells", "resolve_cells", "check_cells",
           "backends_for", "create_sweep", "open_sweep", "resume_sweep", "run_sweep", "split_values", "SWEEP_JSON",
           "FingerprintMismatch", "fingerprint_of", "fingerprint_diff", "recorded_fingerprint", "current_fingerprint",
           "check_fingerprint"]

class GridError(ValueError):
    """A ``--grid`` item that is not ``KEY=V1,V2,...``."""


def split_values(text: str) -> list[str]:
    """Split ``V1,V2,...`` at top-level commas (not inside ``[...]``, ``{...}`` or quotes)."""
    out, cur, depth, quote = [], [], 0, None
    for ch in text:
        if quote:
            cur.append(ch)
            if ch == quote:
                quote = None
            continue
        if ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def parse_grid(items: Sequence[str]) -> list[tuple[str, list[str]]]:
    """``["stages.0.tolerance=0.2,0.3"]`` -> ``[("stages.0.tolerance", ["0.2", "0.3"])]`` (values as YAML text)."""
    out: list[tuple[str, list[str]]] = []
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key or any(not p for p in key.split(".")):
            raise GridError(f"--grid {item!r}: expected KEY=V1,V2,... such as stages.0.tolerance=0.2,0.3")
        values = split_values(text)
        if any(v == "" for v in values):
            raise GridError(f"--grid {key}: a value is empty (got {text!r})")
        if key in (k for k, _ in out):
            raise GridError(f"--grid {key}: given twice (put all its values in one --grid)")
        if len(set(values)) != len(values):
            raise GridError(f"--grid {key}: a value is listed twice (got {text!r})")
        out.append((key, values))
    return out


_UNSAFE = re.compile(r"[^A-Za-z0-9._+=-]+")


def cell_name(index: int, regimen: str, values: Sequence[tuple[str, str]]) -> str:
    """``03-paper-4stage-tolerance=0.2``: index, regimen stem, then each grid key's last part and value."""
    parts = [f"{index:02d}", Path(regimen).stem]
    for key, text in values:
        parts.append(f"{key.rsplit('.', 1)[-1]}={text}")
    name = _UNSAFE.sub("_", "-".join(parts)).strip("._-")
    return name[:120]


@dataclass(frozen=True)
class Cell:
    """One cell: a regimen file and the grid values it takes."""

    name: str
    regimen: str
    grid: tuple[tuple[str, str], ...] = ()    # (KEY, value as YAML text), in --grid order

    def overrides(self, sets: Sequence[str], seed: int | None, backend: str | None) -> list[str]:
        """The ``--set`` items ``kickctl train`` would get: the sweep's sets, the grid values, seed, backend."""
        out = list(sets) + [f"{k}={v}" for k, v in self.grid]
        if seed is not None:
            out.append(f"seed={seed}")
        if backend is not None:
            out.append(f"backend={backend}")
        return out


def plan_cells(regimens: Sequence[str], grid: Sequence[tuple[str, list[str]]]) -> list[Cell]:
    """The cross product of ``regimens`` and the grid's values, in a fixed order."""
    keys = [k for k, _ in grid]
    combos = list(itertools.product(*[vals for _, vals in grid])) if grid else [()]
    cells = []
    for reg in regimens:
        for combo in combos:
            values = tuple(zip(keys, combo))
            cells.append(Cell(cell_name(len(cells), reg, values), str(reg), values))
    return cells


def _grid_issues(exc, grid_keys: set[str]):
    """A RegimenError whose ``--set`` sources that are grid keys read as ``--grid``."""
    from dataclasses import replace

    issues = [RegimenIssue(replace(i.source, flag="--grid"), i.path, i.message)
              if i.source.override in grid_keys else i for i in exc.issues]
    return RegimenError(issues)


def resolve_cells(cells: Sequence[Cell], sets: Sequence[str], seed: int | None, backend: str | None):
    """Each cell's resolved regimen; every problem of every cell is raised at once (RegimenError)."""
    out, issues = [], []
    for cell in cells:
        try:
            out.append(resolve_regimen(cell.regimen, cell.overrides(sets, seed, backend)))
        except RegimenError as e:
            for issue in _grid_issues(e, {k for k, _ in cell.grid}).issues:
                if str(issue) not in {str(x) for x in issues}:
                    issues.append(issue)
    if issues:
        raise RegimenError(issues)
    return out


# ---------------------------------------------------------------------------
# the fingerprint of the resolved cells: what decides whether a sweep folder may be reused
# ---------------------------------------------------------------------------

class FingerprintMismatch(RunError):
    """A sweep folder made for other cells than those asked for; ``differences`` names each one."""

    def __init__(self, path, differences: Sequence[str]):
        self.path, self.differences = Path(path), list(differences)
        super().__init__(f"{path} was made for other cells than these; it is left as it is:\n  "
                         + "\n  ".join(self.differences))


def fingerprint_of(names: Sequence[str], resolved: Sequence, *, seed: int, episodes: int,
                   backend: str | None) -> dict:
    """The fingerprint of a sweep's resolved cells, and the summary that explains a difference.

    Every cell's regimen as resolved (after ``extends:`` and every ``--set``/grid value, every
    default filled in, the seed among them), flattened to ``dotted.key -> text``; with the root
    seed, the episodes, the backend asked for and :data:`kickctl.record.TRIAL_RECORD_VERSION`.
    ``hash`` is a SHA-256 of all of it, so two sweeps reuse each other's runs exactly when the
    trials they would log are the same.
    """
    body = {"trial_record_version": TRIAL_RECORD_VERSION, "seed": seed, "episodes": episodes, "backend": backend,
            "cells": [{"name": n, "regimen": flatten(r.data() if hasattr(r, "data") else r)}
                      for n, r in zip(names, resolved)]}
    return _hashed(body)


def _hashed(body: dict) -> dict:
    digest = hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    return {"hash": digest, **body}


def _readable_as_today(fp: dict) -> dict:
    """``fp`` with a trial record version this kickctl reads and goes on in today's format
    (:data:`kickctl.record.READ_VERSIONS`: its runs resume in today's) taken as today's: the format
    alone does not make a sweep another one (its trials' decisions are the same). Other versions stay."""
    v = fp.get("trial_record_version")
    versions = set(v) if isinstance(v, list) else {v}
    if v == TRIAL_RECORD_VERSION or not versions <= set(READ_VERSIONS):
        return fp
    return _hashed({**{k: x for k, x in fp.items() if k != "hash"}, "trial_record_version": TRIAL_RECORD_VERSION})


def _short(text: str | None, limit: int = 80) -> str:
    if text is None:
        return "(absent)"
    return text if len(text) <= limit else text[:limit - 3] + "..."


#: a flattened field's text when unset: a field the schema gained later is ``null`` when unset, and unset it
#: must leave the trials as they were (a new option is off by default), so it is no difference from a
#: fingerprint recorded before the field existed
UNSET = "null"


def _same_value(a: str | None, b: str | None) -> bool:
    """Two flattened values (``None``: the key is absent) that make no difference (:data:`UNSET`)."""
    return a == b or {a, b} == {None, UNSET}


#: the learner kinds whose goal-loop stages consult their ``reach`` field (only a forward model that
#: predicts outcomes: :meth:`kickctl.training.episode.Episode.check_reach`)
REACH_KINDS = ("gp-forward",)
_STAGE_FIELD = re.compile(r"stages\.(\d+)\.([a-z_]+)(\..*)?")


def _inert(flat: dict, key: str) -> bool:
    """Whether the flattened field ``key`` decides no trial of the cell ``flat``, so that a sweep recorded
    before a default changed, where the change decides nothing, is still the same sweep:

    * the regimen's ``description`` (prose: a regimen ``kickctl decompose`` writes names its source's path,
      which is another on another installation);
    * a stage's goal-loop fields (prowess, ``goal_budget``, ...) under a deep-RL or evolution-strategy
      peer (:data:`~kickctl.regimen.RL_KINDS`: :mod:`kickctl.training.rl` runs its own loop);
    * a stage's ``reach`` (issue 36; a cell recorded before it has none) where the stage searches a
      policy or its learner predicts no outcomes (LWR, the GP inverse model, BoTorch).
    """
    if key == "description":
        return True
    m = _STAGE_FIELD.fullmatch(key)
    if m is None:
        return False
    stage, field = m[1], m[2]
    if field in GOAL_LOOP_FIELDS and flat.get("learner.kind") in RL_KINDS:
        return True
    if field != "reach" or m[3]:
        return False
    if flat.get(f"stages.{stage}.strategy") in POLICY_SEARCHES:
        return True
    own = flat.get(f"stages.{stage}.learner.kind")
    return (flat.get("learner.kind") if own in (None, UNSET) else own) not in REACH_KINDS


def _without_unset(fp: dict) -> dict:
    """``fp`` without its hash and without the cells' :data:`UNSET` fields."""
    cells = [{"name": c.get("name"), "regimen": {k: v for k, v in c.get("regimen", {}).items() if v != UNSET}}
             for c in fp.get("cells", [])]
    return {**{k: v for k, v in fp.items() if k != "hash"}, "cells": cells}


def fingerprint_diff(old: dict, new: dict) -> list[str]:
    """What differs between two fingerprints, one line each (``cell X: stages.0.tolerance: 0.3 -> 0.2``).
    A field present on one side only, :data:`UNSET` where present, is no difference (:func:`_same_value`),
    nor is a field that decides no trial of the cell on either side (:func:`_inert`)."""
    if old.get("hash") == new.get("hash") or _without_unset(old) == _without_unset(new):
        return []
    out = [f"{key}: {old.get(key)!r} -> {new.get(key)!r}"
           for key in ("trial_record_version", "seed", "episodes", "backend") if old.get(key) != new.get(key)]
    was = {c["name"]: c["regimen"] for c in old.get("cells", [])}
    now = {c["name"]: c["regimen"] for c in new.get("cells", [])}
    inert = False  # a field told apart that decides no trial (:func:`_inert`)
    for name in [c["name"] for c in old.get("cells", [])]:
        if name not in now:
            out.append(f"cell {name}: in the sweep folder, not asked for")
    for name, flat in now.items():
        if name not in was:
            out.append(f"cell {name}: asked for, not in the sweep folder")
            continue
        for key in dict.fromkeys([*was[name], *flat]):
            if _same_value(was[name].get(key), flat.get(key)):
                continue
            if _inert(was[name], key) and _inert(flat, key):
                inert = True
            else:
                out.append(f"cell {name}: {key}: {_short(was[name].get(key))} -> {_short(flat.get(key))}")
    if [c["name"] for c in old.get("cells", [])] != list(now) and set(was) == set(now):
        out.append("the cells are in another order")
    return out or ([] if inert else ["the fingerprint differs (hash only)"])


def recorded_fingerprint(sweep: "Sweep") -> dict:
    """The fingerprint stored in ``sweep.json``; for a sweep made before it was stored, the one of
    what its runs were trained on (each run's ``regimen.yaml``, the resolved regimen it logged)."""
    if isinstance(sweep.record.get("fingerprint"), dict):
        return sweep.record["fingerprint"]
    cells = sweep.record["cells"]
    resolved = [load_regimen(sweep.cell_run(c).regimen_yaml).model_dump(mode="json") for c in cells]
    fp = fingerprint_of([c["name"] for c in cells], resolved, seed=sweep.record["seed"],
                        episodes=sweep.record["episodes"], backend=sweep.record.get("backend"))
    versions = {sweep.cell_run(c).record_version() for c in cells}
    if versions != {TRIAL_RECORD_VERSION}:
        fp["trial_record_version"] = sorted(versions)[0] if len(versions) == 1 else sorted(versions)
        fp["hash"] = "legacy"
    return fp


def current_fingerprint(sweep: "Sweep") -> dict:
    """The fingerprint of the sweep's cells resolved again today: each cell's regimen file with the
    overrides its run was made with (so an edited regimen file shows)."""
    cells = sweep.record["cells"]
    missing = [c["regimen"] for c in cells if not Path(c["regimen"]).is_file()]
    if missing:
        raise RunError(f"{sweep.path}: cannot check the cells against their regimen files: "
                       f"{', '.join(dict.fromkeys(missing))} not found (run from the folder the sweep was made in)")
    resolved = [resolve_regimen(c["regimen"], sweep.cell_run(c).info().get("overrides", [])) for c in cells]
    return fingerprint_of([c["name"] for c in cells], resolved, seed=sweep.record["seed"],
                          episodes=sweep.record["episodes"], backend=sweep.record.get("backend"))


def check_fingerprint(sweep: "Sweep", wanted: dict | None = None) -> None:
    """Refuse (:class:`FingerprintMismatch`) a sweep folder whose recorded fingerprint is not
    ``wanted`` (default: :func:`current_fingerprint`, its own cells resolved again)."""
    diff = fingerprint_diff(_readable_as_today(recorded_fingerprint(sweep)),
                            current_fingerprint(sweep) if wanted is None else wanted)
    if diff:
        raise FingerprintMismatch(sweep.path, diff)


@dataclass
class SweepResult:
    """How a call of :func:`run_sweep` ended."""

    sweep: Sweep
    status: str
    trained: list[TrainResult]
    evaluated: int = 0


def create_sweep(out: Path | str, name: str | None, cells: Sequence[Cell], resolved: Sequence, *,
                 sets: Sequence[str], seed: int, episodes: int, backend: str | None, grid,
                 executor: str, jobs: int, backends: dict[BackendSpec, Any],
                 argv: Sequence[str] | None = None) -> tuple[Sweep, list[tuple[Run, Any]]]:
    """Make the sweep folder, one run per cell (each locked by this process), and ``sweep.json``.

    ``backends`` holds a built backend per spec (its description goes into each run.json).
    """
    path = make_dir(out, name, what="sweep", hint="choose another --name, or --resume it")
    record = {
        "status": "running", "seed": seed, "episodes": episodes, "backend": backend,
        "regimens": sorted({c.regimen for c in cells}, key=[c.regimen for c in cells].index),
        "grid": [{"key": k, "values": v} for k, v in grid], "sets": list(sets),
        "executor": executor, "jobs": jobs, "argv": list(sys.argv if argv is None else argv),
        "start": now_iso(), "end": None, "pid": os.getpid(), "host": socket.gethostname(), "resumed": [],
        "cells": [],
        "fingerprint": fingerprint_of([c.name for c in cells], resolved, seed=seed, episodes=episodes,
                                      backend=backend),
    }
    sweep = Sweep(path, record)
    runs = []
    for cell, res in zip(cells, resolved):
        overrides = cell.overrides(sets, seed, backend)
        spec = BackendSpec.of(res.regimen)
        run = create_run(res, out=path, name=cell.name, episodes=episodes, regimen_file=cell.regimen,
                         overrides=overrides, backend_description=backends[spec].describe(), jobs=jobs,
                         argv=argv, extra_info={"sweep": str(path)})
        record["cells"].append({"name": cell.name, "regimen": cell.regimen,
                                "overrides": {k: parse_set(f"{k}={v}")[1] for k, v in cell.grid},
                                "run": cell.name, "status": "running", "evaluated": False})
        runs.append((run, res.regimen))
    sweep.save()  # before the first trial
    return sweep, runs


def resume_sweep(sweep: Sweep, *, argv: Sequence[str] | None = None,
                 fingerprint: dict | None = None) -> list[tuple[Run, Any]]:
    """Take over a sweep whose driver stopped or died: the runs of its unfinished cells, locked.

    Refused (:class:`FingerprintMismatch`, naming each difference) when the cells resolved again
    (``fingerprint``, default :func:`current_fingerprint`: each regimen file as it is now) are not
    those the sweep was made for: a regimen edited since would otherwise continue other trials.
    """
    st = sweep.status()
    if st == "running":
        raise RunError(f"sweep {sweep.path} is still running (process {sweep.record.get('pid')} on "
                       f"{sweep.record.get('host')})")
    check_fingerprint(sweep, fingerprint)
    runs = []
    preps = []
    for cell in sweep.record["cells"]:
        run_dir = sweep.path / cell["run"]
        res = prepare_resume(run_dir)  # refuses a damaged or busy run before anything is written
        preps.append((cell, res))
    for cell, res in preps:
        if not res.completed:
            take_over(res, argv=argv)
            runs.append((res.run, res.resolved.regimen))
            cell["status"] = "running"
    sweep.record.update(status="running", end=None, pid=os.getpid(), host=socket.gethostname(),
                        resumed=sweep.record.get("resumed", []) + [
                            {"at": now_iso(), "argv": list(sys.argv if argv is None else argv), "was": st}])
    sweep.save()
    return runs


def run_sweep(sweep: Sweep, runs: Sequence[tuple[Run, Any]], *, executor, evaluate: bool = True,
              progress=None, should_stop: Callable[[], bool] | None = None, fsync: bool = True,
              log: Callable[[str], None] | None = None) -> SweepResult:
    """Train the given cells' runs in one executor call, then evaluate every episode not yet evaluated.

    ``sweep.json`` is updated as each cell's run finishes, and at the end. A stop (``should_stop``,
    or the process-wide request of :mod:`kickctl.stopping` that a signal makes) ends the evaluation
    at the next condition boundary: the evaluations that ended are kept, the sweep is recorded
    ``interrupted``, and ``--resume`` evaluates only the episodes left. A KeyboardInterrupt (a second
    Ctrl-C) is recorded the same way, never leaving ``sweep.json`` saying ``running``.
    """
    should_stop = should_stop or (lambda: False)
    name_of = {str(sweep.path / c["run"]): c["name"] for c in sweep.record["cells"]}

    def stopped() -> bool:
        return should_stop() or stopping.requested()

    def cell_done(res: TrainResult) -> None:
        sweep.update_cell(name_of[str(res.run.path)], status=res.status)

    trained: dict = {}
    n_eval = 0
    broken = False
    try:
        trained = train_runs(runs, executor=executor, progress=progress, should_stop=should_stop, fsync=fsync,
                             on_run_done=cell_done)
        if evaluate and not stopped():
            jobs = []
            for c in sweep.record["cells"]:
                run = sweep.cell_run(c)
                if c.get("evaluated") or run.status() != "completed":
                    continue
                left = [i for i in range(run.episodes()) if run.evaluation(i) is None]  # a resume: what is left
                jobs += evaluation_jobs(run, load_regimen(run.regimen_yaml), episodes=left)
            results = evaluate_jobs(executor, jobs, log=log)
            n_eval = len(results)
            cut = stopped()
            for c in sweep.record["cells"]:
                mine = [job.key for job in jobs if job.run == str(sweep.path / c["run"])]
                if mine and (not cut or all(k in results for k in mine)):
                    c["evaluated"] = True
    except KeyboardInterrupt:  # a second Ctrl-C: stop now, but say so in sweep.json
        broken = True
    while True:  # a Ctrl-C that lands while the end is written is one more: the end is written again
        try:
            status = _record_end(sweep, broken=broken or stopped())
            break
        except KeyboardInterrupt:
            broken = True
    return SweepResult(sweep, status, trained, n_eval)


def _record_end(sweep: Sweep, *, broken: bool) -> str:
    """Write how the sweep ended into ``sweep.json`` (atomically, so writing it again is safe): ``broken``
    (stopped, or a KeyboardInterrupt) leaves a cell that was running ``interrupted``, and the sweep too."""
    if broken:
        for c in sweep.record["cells"]:
            if c.get("status") == "running":
                c["status"] = "interrupted"
    statuses = [c.get("status") for c in sweep.record["cells"]]
    if broken or "interrupted" in statuses or "running" in statuses:
        status = "interrupted"
    elif "failed" in statuses:
        status = "failed"
    else:
        status = "completed"
    sweep.record.update(status=status, end=now_iso())
    sweep.save()
    return status


def check_cells(cells: Sequence[Cell], resolved: Sequence, backends: dict[BackendSpec, Any]) -> None:
    """The checks that need a backend (h names, demonstration lengths), for every cell at once."""
    issues = []
    for cell, res in zip(cells, resolved):
        try:
            check_against_backend(res, backends[BackendSpec.of(res.regimen)])
        except RegimenError as e:
            issues += [i for i in _grid_issues(e, {k for k, _ in cell.grid}).issues
                       if str(i) not in {str(x) for x in issues}]
    if issues:
        raise RegimenError(issues)


def backends_for(resolved: Sequence) -> dict[BackendSpec, Any]:
    """One built backend per distinct spec of the cells (closed by the caller)."""
    out: dict[BackendSpec, Any] = {}
    for res in resolved:
        spec = BackendSpec.of(res.regimen)
        if spec not in out:
            out[spec] = build_backend(spec)
    return out
