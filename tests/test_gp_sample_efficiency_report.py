"""benchmarks/gp_sample_efficiency.py on kickctl.study: its studies, the baseline's swap, and its text
(benchmarks/reports/gp-sample-efficiency.md.j2), whose numbers are checked against a brute-force
recomputation from the rows they come from (the signed-rank p by enumerating every sign pattern).

The studies themselves (PyBullet, 20 episodes a model and task) are run by hand."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys

import numpy as np
import pytest

from benchmark_module import ROOT, load_benchmark
from kickctl.study import ResultTable
from kickctl.study.markdown import fmt_p
from markdown_check import check_markdown


@pytest.fixture(scope="module")
def gse():
    return load_benchmark("gp_sample_efficiency")


def _exact_signed_rank_p(d) -> float:
    """Two-sided p of Wilcoxon's signed-rank statistic for distinct nonzero |d|, by enumerating the 2^n signs."""
    ranks = np.argsort(np.argsort(np.abs(d))) + 1
    observed = ranks[np.asarray(d) > 0].sum()
    total = ranks.sum()
    stats = [sum(r for r, s in zip(ranks, signs) if s) for signs in itertools.product([0, 1], repeat=len(d))]
    extreme = min(observed, total - observed)
    return min(1.0, 2 * np.mean([s <= extreme for s in stats]))


def _tables(n, rng, worse_trials=False):
    tables = {}
    base = {"trials_total": rng.permutation(np.arange(20, 20 + 7 * n, 7)).astype(float),
            "mean_error": rng.uniform(0.03, 0.08, n), "worst_error": rng.uniform(0.1, 0.4, n)}
    shift = {"trials_total": np.arange(1, n + 1) * (1.0 if worse_trials else rng.choice([-1, 1], n)),
             "mean_error": rng.normal(0, 0.01, n), "worst_error": rng.normal(0, 0.05, n)}
    for model in ("new", "old"):
        rows = []
        for e in rng.permutation(n):  # the table's order is not the episodes' order
            row = {"cell": "00-x", "episode": int(e), "converged": bool(e % 3), "evaluated": True, "curve": {}}
            for m in base:
                row[m] = float(base[m][e] + (shift[m][e] if model == "new" else 0.0))
            rows.append(row)
        tables[model] = ResultTable(rows)
    return tables


def test_both_models_run_the_same_study_and_the_folders_say_which(gse):
    for task, regimen, _, _ in gse.TASKS:
        spec = gse.study(regimen, gse.SEED, 20)
        assert [c.regimen for c in spec.sweep_cells()] == [f"regimens/{regimen}"]
        assert spec.fingerprint()["hash"] != gse.study(regimen, gse.SEED + 1, 20).fingerprint()["hash"]
        assert gse.folder(task, "new", 1) != gse.folder(task, "old", 1)


def test_the_baseline_is_swapped_in_at_import_only_when_asked():
    code = ("import sys; sys.path[:0] = ['tests', 'benchmarks']; from benchmark_module import load_benchmark; "
            "load_benchmark('gp_sample_efficiency'); import gp_baseline, kickctl.learning.gp as gp; "
            "print(gp.GPForward is gp_baseline.GPForward)")
    for flag, want in (("1", "True"), ("0", "False")):
        done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                              env=dict(os.environ, KICKCTL_GP_BASELINE=flag), check=True)
        assert done.stdout.split()[-1] == want


@pytest.mark.parametrize("worse", [False, True])
def test_the_sections_numbers_are_the_rows_and_the_text_is_well_formed_markdown(gse, tmp_path, worse):
    rng = np.random.default_rng(11)
    n = 8
    tables = _tables(n, rng, worse_trials=worse)
    sec = gse.task_section("rolling", "one-stage-gp.yaml", {"new": tmp_path / "a", "old": tmp_path / "b"}, tables,
                           "m", 1.0)
    new, old = ({r["episode"]: r for r in tables[m].rows()} for m in ("new", "old"))
    for (metric, label, _), line in zip(gse.METRICS, sec["tests"]):
        d = [new[e][metric] - old[e][metric] for e in range(n)]
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[:4] == [label, str(sum(x < 0 for x in d)), str(sum(x > 0 for x in d)), str(sum(x == 0 for x in d))]
        assert cells[4] == fmt_p({"p": _exact_signed_rank_p(d)})
    mean_trials = np.mean([r["trials_total"] for r in new.values()])
    assert sec["rows"][0].startswith(f"| today's (`kickctl.learning.gp`) | {sum(r['converged'] for r in new.values())}/{n} | "
                                     f"{mean_trials:.3g} ± ")
    # every pair worse by a distinct amount: p = 2 / 2^8, and the verdict says so
    assert sec["verdict"].startswith("trials higher (p 0.0078)" if worse else "trials no difference found")
    text = gse.render("gp-sample-efficiency.md.j2", cmd="python benchmarks/gp_sample_efficiency.py", now="now",
                      seed=4646, episodes=n, tasks=[sec, sec])
    assert len(check_markdown(text)) == 4 and "## What it says" in text and "root seed 4646" in text
