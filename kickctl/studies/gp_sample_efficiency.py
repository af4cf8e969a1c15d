"""Sample efficiency of the fast GP forward model on a seed nothing was tuned on (issue 19, item 4;
docs/gp-sample-efficiency.md).

It writes docs/gp-sample-efficiency.md from the runs it makes (a finished study is reused, a stopped one
resumed, both only when the fingerprint of the resolved cells matches: :mod:`kickctl.study`)::

    kickctl study run gp-sample-efficiency --jobs 2 --out /work/runs-26 --doc docs/gp-sample-efficiency.md

Each task's default regimen (``one-stage-gp.yaml``, ``stand-kick-noisy-gp.yaml``) runs on the PyBullet
backend, 20 episodes, root seed 4646, with today's forward model (:mod:`kickctl.learning.gp`). Root seed 4646
chose nothing and is used by no other report.

Until the baseline's retirement this script also ran the model before issue 19 (``benchmarks/gp_baseline.py``)
on the same seeds and compared the two pair by pair. That comparison, measured on 2026-12-22, is quoted in the
report as it was measured (the template's last section); the script and the baseline that made it are at git
tag ``gp-baseline-retired``.
"""

from __future__ import annotations

from pathlib import Path

from kickctl.api import UsageError
from kickctl.format import fmt_mean
from kickctl.studies import TEMPLATES
from kickctl.study import Cell, ResultTable, Study, run_study
from kickctl.study.common import command, regimen as shipped, render, stamp, stderr_log, summary_line, write_doc

NAME = "gp-sample-efficiency"
DOC = "gp-sample-efficiency.md"
SEED = 4646
EPISODES = 20
#: (task, regimen, unit, metres -> unit)
TASKS = (("rolling", "one-stage-gp.yaml", "m", 1.0), ("stand", "stand-kick-noisy-gp.yaml", "cm", 100.0))
METRICS = (("trials_total", "trials", 1.0), ("mean_error", "mean error", None), ("worst_error", "mean worst case", None))


def study(regimen: str, seed: int, episodes: int, backend: str | None = None, budget: int | None = None) -> Study:
    """One task's study: its default regimen, the root seed and episodes (``backend``, ``budget``: every
    cell's, for a smaller run than the report's)."""
    return Study(cells=(Cell(shipped(regimen)),), seed=seed, episodes=episodes, backend=backend,
                 sets=() if budget is None else (f"budget={budget}",))


def folder(task: str, seed: int) -> str:
    return f"{task}-gp-{seed}"


def task_section(task: str, regimen: str, path: Path, table: ResultTable, unit: str, scale: float) -> dict:
    """The template's section of one task: today's model's row from its study's table."""
    cells = [f"{sum(bool(v) for v in table.column('converged'))}/{len(table)}"]
    for metric, _, s in METRICS:
        cells.append(fmt_mean(table.describe(metric), 3, se_digits=2, median=True, scale=s or scale))
    row = "| today's (`kickctl.learning.gp`) | " + " | ".join(cells) + " |"
    return {"title": task.capitalize(), "regimen": regimen, "unit": unit, "rows": [row], "path": str(path)}


def describe() -> str:
    """One line: what the study measures."""
    return summary_line(__doc__)


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None, seed: int = SEED,
        episodes: int = EPISODES, tasks: list[str] | None = None, backend: str | None = None,
        budget: int | None = None) -> Path:
    """Run or reuse the tasks' studies under ``out`` and write the report (default
    ``out/gp-sample-efficiency.md``). ``tasks`` (``rolling``, ``stand``; default both), ``backend`` and
    ``budget`` (trials an episode) make a smaller run than the report's."""
    known = [t[0] for t in TASKS]
    if set(tasks or ()) - set(known):
        raise UsageError(f"tasks: no such task {', '.join(sorted(set(tasks) - set(known)))} (expected some of "
                         f"{', '.join(known)})")
    log = log or stderr_log()
    sections, results = [], []
    for task, regimen, unit, scale in TASKS:
        if tasks and task not in tasks:
            continue
        res = run_study(study(regimen, seed, episodes, backend, budget), out, folder(task, seed), jobs=jobs, log=log)
        log(f"{task}: {res.how} {res.path}")
        results.append(res)
        sections.append(task_section(task, regimen, res.path, ResultTable.from_sweep(res.path), unit, scale))
    cmd = command(NAME, jobs=jobs, out=out, seed=seed if seed != SEED else None,
                  episodes=episodes if episodes != EPISODES else None, tasks=tasks, backend=backend, budget=budget)
    return write_doc(render(TEMPLATES / "gp-sample-efficiency.md.j2", cmd=cmd, now=stamp(results), seed=seed,
                            episodes=episodes, backend=backend or "PyBullet", tasks=sections), doc, out, DOC)
