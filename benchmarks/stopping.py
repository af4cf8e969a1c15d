"""The model-based stopping rule against prowess: trials and evaluation error, both tasks (docs/stopping.md).

Run by hand; it writes docs/stopping.md from the runs it makes (a finished study is reused, a stopped one
resumed, both only when the fingerprint of the resolved cells matches: :mod:`kickctl.study`)::

    python benchmarks/stopping.py --jobs 2 --out /work/runs-20

Each task's default regimen (``one-stage-gp.yaml``, ``stand-kick-noisy-gp.yaml``: the stage is learned after
``prowess`` first-attempt successes in a row) is run beside the same regimen with ``stop: {kind:
predicted-error}`` (``*-sure.yaml``: learned when the forward model predicts a success rate of at least
95% over 64 fixed probe conditions), 20 episodes each on the PyBullet backend, root seed 7071. The rule's
settings are its schema defaults; root seed 6061 ran a first version of the rule (the template's History),
7071 chose nothing and is used by no other report. The prose is ``benchmarks/reports/stopping.md.j2``.
"""

from __future__ import annotations

import datetime as dt
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report_common import render, report_parser, stderr_log  # noqa: E402  (a script beside it, not a package)

from kickctl.compare import rank_test
from kickctl.study import Cell, Study, run_study
from kickctl.study.markdown import fmt_mean, fmt_p

SEED = 7071
EPISODES = 20
#: (task, prowess regimen, the same with the rule, unit, metres -> unit)
TASKS = (("rolling", "one-stage-gp.yaml", "one-stage-gp-sure.yaml", "m", 1.0),
         ("stand", "stand-kick-noisy-gp.yaml", "stand-kick-noisy-gp-sure.yaml", "cm", 100.0))


def study(prowess: str, sure: str, seed: int, episodes: int) -> Study:
    return Study(cells=(Cell(f"regimens/{prowess}"), Cell(f"regimens/{sure}")), seed=seed, episodes=episodes)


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


def main() -> None:
    a = report_parser(__doc__.splitlines()[0], "stopping.md", seed=SEED, episodes=EPISODES).parse_args()
    log = stderr_log()
    sections = []
    for task, prowess, sure, unit, scale in TASKS:
        spec = study(prowess, sure, a.seed, a.episodes)
        res = run_study(spec, a.out, f"{task}-stop-{a.seed}", jobs=a.jobs, log=log)
        log(f"{task}: {res.how} {res.path}")
        sections.append(task_section(task, spec, res.path, res.table(), unit, scale))
    now = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = f"python benchmarks/stopping.py --jobs {a.jobs} --seed {a.seed} --out {a.out}"
    a.doc.write_text(render("stopping.md.j2", cmd=cmd, now=now, seed=a.seed, episodes=a.episodes, tasks=sections))
    print(f"wrote {a.doc}")


if __name__ == "__main__":
    main()
