"""The model-based stopping rule against prowess: trials and evaluation error, both tasks (docs/stopping.md).

It writes docs/stopping.md from the runs it makes (a finished study is reused, a stopped one resumed, both
only when the fingerprint of the resolved cells matches: :mod:`kickctl.study`)::

    kickctl study run stopping --jobs 2 --out /work/runs-20 --doc docs/stopping.md

Each task's default regimen (``one-stage-gp.yaml``, ``stand-kick-noisy-gp.yaml``: the stage is learned after
``prowess`` first-attempt successes in a row) is run beside the same regimen with ``stop: {kind:
predicted-error}`` (``*-sure.yaml``: learned when the forward model predicts a success rate of at least
95% over 64 fixed probe conditions), 20 episodes each on the PyBullet backend, root seed 7071. The rule's
settings are its schema defaults; root seed 6061 ran a first version of the rule (the template's History),
7071 chose nothing and is used by no other report. The prose is ``templates/stopping.md.j2``.
"""

from __future__ import annotations

from pathlib import Path

from kickctl.comparison import rank_test
from kickctl.format import fmt_mean, fmt_p
from kickctl.studies import TEMPLATES
from kickctl.study import Cell, Study, run_study
from kickctl.study.common import command, regimen, render, stamp, stderr_log, summary_line, write_doc

NAME = "stopping"
DOC = "stopping.md"
SEED = 7071
EPISODES = 20
#: (task, prowess regimen, the same with the rule, unit, metres -> unit)
TASKS = (("rolling", "one-stage-gp.yaml", "one-stage-gp-sure.yaml", "m", 1.0),
         ("stand", "stand-kick-noisy-gp.yaml", "stand-kick-noisy-gp-sure.yaml", "cm", 100.0))


def study(prowess: str, sure: str, seed: int, episodes: int) -> Study:
    return Study(cells=(Cell(regimen(prowess)), Cell(regimen(sure))), seed=seed, episodes=episodes)


def task_section(task: str, spec: Study, path: Path, table, unit: str, scale: float) -> dict:
    """The numbers of one task's rows (the prowess cell, then the rule's), formatted for the template."""
    by = table.by_cell()
    a, b = (by[c.name] for c in spec.sweep_cells())
    rows = []
    for name, t in (("prowess", a), ("predicted-error", b)):
        success = t.describe("success_rate")
        rows.append(f"| {name} (`{Path(t.rows()[0]['regimen']).name}`) | {sum(bool(v) for v in t.column('converged'))}"
                    f"/{len(t)} | {fmt_mean(t.describe('trials_total'), 3, se_digits=2, median=True)} | "
                    f"{fmt_mean(t.describe('mean_error'), 3, se_digits=2, median=True, scale=scale)} | "
                    f"{fmt_mean(t.describe('worst_error'), 3, se_digits=2, median=True, scale=scale)} | "
                    f"{success['mean']:.0%} |")
    fewer = 1 - b.describe("trials_total")["mean"] / a.describe("trials_total")["mean"]
    return {"title": task.capitalize(), "path": str(path), "unit": unit, "rows": rows,
            "p_trials": fmt_p(rank_test(a.values("trials_total"), b.values("trials_total"))),
            "p_error": fmt_p(rank_test(a.values("mean_error"), b.values("mean_error"))),
            "fewer": f"{fewer:.0%}", "ratio": f"{b.describe('mean_error')['mean'] / a.describe('mean_error')['mean']:.2f}",
            "success": f"{b.describe('success_rate')['mean']:.0%}"}


def describe() -> str:
    """One line: what the study measures."""
    return summary_line(__doc__)


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None, seed: int = SEED,
        episodes: int = EPISODES) -> Path:
    """Run or reuse both tasks' studies under ``out`` and write the report (default ``out/stopping.md``)."""
    log = log or stderr_log()
    sections, results = [], []
    for task, prowess, sure, unit, scale in TASKS:
        spec = study(prowess, sure, seed, episodes)
        res = run_study(spec, out, f"{task}-stop-{seed}", jobs=jobs, log=log)
        log(f"{task}: {res.how} {res.path}")
        results.append(res)
        sections.append(task_section(task, spec, res.path, res.table(), unit, scale))
    cmd = command(NAME, jobs=jobs, out=out, seed=seed if seed != SEED else None,
                  episodes=episodes if episodes != EPISODES else None)
    return write_doc(render(TEMPLATES / "stopping.md.j2", cmd=cmd, now=stamp(results), seed=seed, episodes=episodes,
                            tasks=sections), doc, out, DOC)
