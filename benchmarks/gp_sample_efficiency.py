"""Sample efficiency of the fast GP forward model on a seed nothing was tuned on (issue 19, item 4;
docs/gp-sample-efficiency.md).

Run by hand; it writes docs/gp-sample-efficiency.md from the runs it makes (a finished study is reused, a
stopped one resumed, both only when the fingerprint of the resolved cells matches: :mod:`kickctl.study`)::

    python benchmarks/gp_sample_efficiency.py --jobs 2 --out /work/runs-26

Each task's default regimen (``one-stage-gp.yaml``, ``stand-kick-noisy-gp.yaml``) runs on the PyBullet
backend, 20 episodes, root seed 4646, with today's forward model (:mod:`kickctl.learning.gp`). Root seed 4646
chose nothing and is used by no other report.

Until the baseline's retirement this script also ran the model before issue 19 (``benchmarks/gp_baseline.py``)
on the same seeds and compared the two pair by pair. That comparison, measured on 2026-12-22, is quoted in the
report as it was measured (the template's last section); the script and the baseline that made it are at git
tag ``gp-baseline-retired``.
"""

from __future__ import annotations

import datetime as dt
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report_common import render, report_parser, stderr_log  # noqa: E402  (a script beside it, not a package)

from kickctl.study import Cell, ResultTable, Study, run_study  # noqa: E402
from kickctl.study.markdown import fmt_mean  # noqa: E402

SEED = 4646
EPISODES = 20
#: (task, regimen, unit, metres -> unit)
TASKS = (("rolling", "one-stage-gp.yaml", "m", 1.0), ("stand", "stand-kick-noisy-gp.yaml", "cm", 100.0))
METRICS = (("trials_total", "trials", 1.0), ("mean_error", "mean error", None), ("worst_error", "mean worst case", None))


def study(regimen: str, seed: int, episodes: int) -> Study:
    return Study(cells=(Cell(f"regimens/{regimen}"),), seed=seed, episodes=episodes)


def folder(task: str, seed: int) -> str:
    return f"{task}-gp-{seed}"


def task_section(task: str, regimen: str, path: Path, table: ResultTable, unit: str, scale: float) -> dict:
    """The template's section of one task: today's model's row from its study's table."""
    cells = [f"{sum(bool(v) for v in table.column('converged'))}/{len(table)}"]
    for metric, _, s in METRICS:
        cells.append(fmt_mean(table.describe(metric), 3, se_digits=2, median=True, scale=s or scale))
    row = "| today's (`kickctl.learning.gp`) | " + " | ".join(cells) + " |"
    return {"title": task.capitalize(), "regimen": regimen, "unit": unit, "rows": [row], "path": str(path)}


def main() -> None:
    ap = report_parser(__doc__.splitlines()[0], "gp-sample-efficiency.md", seed=SEED, episodes=EPISODES)
    a = ap.parse_args()
    log = stderr_log()
    sections = []
    for task, regimen, unit, scale in TASKS:
        res = run_study(study(regimen, a.seed, a.episodes), a.out, folder(task, a.seed), jobs=a.jobs, log=log)
        log(f"{task}: {res.how} {res.path}")
        sections.append(task_section(task, regimen, res.path, ResultTable.from_sweep(res.path), unit, scale))
    now = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = f"python benchmarks/gp_sample_efficiency.py --jobs {a.jobs} --seed {a.seed} --out {a.out}"
    a.doc.write_text(render("gp-sample-efficiency.md.j2", cmd=cmd, now=now, seed=a.seed, episodes=a.episodes,
                            tasks=sections))
    print(f"wrote {a.doc}")


if __name__ == "__main__":
    main()
