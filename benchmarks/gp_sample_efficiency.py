"""Sample efficiency of the fast GP forward model against the model before issue 19, same regimens and seeds
(issue 19, item 4; docs/gp-sample-efficiency.md).

Run by hand; it writes docs/gp-sample-efficiency.md from the runs it makes (a finished study is reused, a
stopped one resumed, both only when the fingerprint of the resolved cells matches: :mod:`kickctl.study`)::

    python benchmarks/gp_sample_efficiency.py --jobs 2 --out /work/runs-26

Each task's default regimen (``one-stage-gp.yaml``, ``stand-kick-noisy-gp.yaml``) runs twice on the PyBullet
backend, 20 episodes, root seed 4646: with today's forward model (:mod:`kickctl.learning.gp`) and with the
module as it was before issue 19 (``benchmarks/gp_baseline.py``, verbatim: scikit-learn's refits at every
refit size with one random restart, L-BFGS-B from each start with numeric gradients, evaluation one
condition at a time). Episode i of both sweeps has the same seed, so the two are compared pair by pair
(Wilcoxon signed-rank) and as samples (Mann-Whitney U). Root seed 4646 chose nothing and is used by no other
report. The baseline's sweep runs in a child process of this script with ``KICKCTL_GP_BASELINE=1``, which
swaps the model in at import, in the child and in its spawned workers (which import this file again).
"""

from __future__ import annotations

import datetime as dt
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report_common import render, report_parser, stderr_log  # noqa: E402  (a script beside it, not a package)

if os.environ.get("KICKCTL_GP_BASELINE") == "1":  # the model before issue 19, here and in every worker
    import gp_baseline_swap  # noqa: E402

    gp_baseline_swap.swap_in()

from kickctl.compare import rank_test  # noqa: E402
from kickctl.study import Cell, ResultTable, Study, run_study  # noqa: E402
from kickctl.study.markdown import fmt_mean, fmt_p  # noqa: E402

SEED = 4646
EPISODES = 20
#: (task, regimen, unit, metres -> unit)
TASKS = (("rolling", "one-stage-gp.yaml", "m", 1.0), ("stand", "stand-kick-noisy-gp.yaml", "cm", 100.0))
METRICS = (("trials_total", "trials", 1.0), ("mean_error", "mean error", None), ("worst_error", "mean worst case", None))


def study(regimen: str, seed: int, episodes: int) -> Study:
    return Study(cells=(Cell(f"regimens/{regimen}"),), seed=seed, episodes=episodes)


def folder(task: str, model: str, seed: int) -> str:
    return f"{task}-gp-{model}-{seed}"


def paired_test(a, b) -> dict:
    """Two-sided Wilcoxon signed-rank test of the pairs (a_i, b_i), as ``{"test", "p", "n"}`` (p None when every
    pair is tied)."""
    from scipy.stats import wilcoxon

    d = [x - y for x, y in zip(a, b) if x is not None and y is not None]
    p = float(wilcoxon(d, zero_method="zsplit").pvalue) if any(d) else None
    return {"test": "wilcoxon", "p": p, "n": len(d)}


def task_section(task: str, regimen: str, paths: dict, tables: dict, unit: str, scale: float) -> dict:
    new, old = (sorted(tables[m].rows(), key=lambda r: r["episode"]) for m in ("new", "old"))
    assert [r["episode"] for r in new] == [r["episode"] for r in old], "the two sweeps' episodes differ"
    rows, tests, verdicts = [], [], []
    for model, t in (("today's (`kickctl.learning.gp`)", tables["new"]), ("before issue 19 (`gp_baseline`)",
                                                                        tables["old"])):
        cells = [f"{sum(bool(v) for v in t.column('converged'))}/{len(t)}"]
        for metric, _, s in METRICS:
            cells.append(fmt_mean(t.describe(metric), 3, se_digits=2, median=True, scale=s or scale))
        rows.append(f"| {model} | " + " | ".join(cells) + " |")
    for metric, label, _ in METRICS:
        a, b = [r[metric] for r in new], [r[metric] for r in old]
        better = sum(x < y for x, y in zip(a, b))
        worse = sum(x > y for x, y in zip(a, b))
        paired, ranks = paired_test(a, b), rank_test(a, b)
        tests.append(f"| {label} | {better} | {worse} | {len(a) - better - worse} | {fmt_p(paired)} | {fmt_p(ranks)} |")
        verdicts.append(f"{label} {verdict(a, b, paired)}")
    return {"title": task.capitalize(), "regimen": regimen, "unit": unit, "rows": rows, "tests": tests,
            "new": str(paths["new"]), "old": str(paths["old"]), "verdict": "; ".join(verdicts)}


def verdict(a, b, paired: dict, level: float = 0.05) -> str:
    """``lower`` or ``higher`` (today's against the baseline, by the means) where the paired test finds a
    difference at ``level``, else ``no difference found``; with its p."""
    p = paired["p"]
    if p is None or p >= level:
        return f"no difference found (p {fmt_p(paired)})"
    mean_a, mean_b = (sum(v) / len(v) for v in (a, b))
    return f"{'lower' if mean_a < mean_b else 'higher'} (p {fmt_p(paired)})"


def main() -> None:
    ap = report_parser(__doc__.splitlines()[0], "gp-sample-efficiency.md", seed=SEED, episodes=EPISODES)
    ap.add_argument("--only", help="internal: run one study (TASK:new or TASK:old) in this process and stop")
    a = ap.parse_args()
    log = stderr_log()
    if a.only:  # the child: one study, with the model this process was started with
        task, model = a.only.split(":")
        regimen = dict((t, r) for t, r, *_ in TASKS)[task]
        res = run_study(study(regimen, a.seed, a.episodes), a.out, folder(task, model, a.seed), jobs=a.jobs, log=log)
        log(f"{task} ({model} model): {res.how} {res.path}")
        return
    sections = []
    for task, regimen, unit, scale in TASKS:
        paths, tables = {}, {}
        for model in ("new", "old"):
            env = dict(os.environ, KICKCTL_GP_BASELINE="1" if model == "old" else "0")
            subprocess.run([sys.executable, __file__, "--only", f"{task}:{model}", "--jobs", str(a.jobs), "--seed",
                            str(a.seed), "--episodes", str(a.episodes), "--out", str(a.out)], env=env, check=True)
            # read, not run: this process has today's model, and the child finished and evaluated the study
            paths[model] = a.out / folder(task, model, a.seed)
            tables[model] = ResultTable.from_sweep(paths[model])
        sections.append(task_section(task, regimen, paths, tables, unit, scale))
    now = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = f"python benchmarks/gp_sample_efficiency.py --jobs {a.jobs} --seed {a.seed} --out {a.out}"
    a.doc.write_text(render("gp-sample-efficiency.md.j2", cmd=cmd, now=now, seed=a.seed, episodes=a.episodes,
                            tasks=sections))
    print(f"wrote {a.doc}")


if __name__ == "__main__":
    main()
