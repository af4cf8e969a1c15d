"""kickctl.studies.gp_sample_efficiency on kickctl.study: its studies and its text
(templates/gp-sample-efficiency.md.j2), whose numbers on today's model are checked against a
recomputation from the rows they come from, and whose comparison with the retired baseline is quoted as
docs/gp-sample-efficiency.md recorded it.

The studies themselves (PyBullet, 20 episodes a task) are run by hand."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from kickctl.studies import TEMPLATES, gp_sample_efficiency as gse
from kickctl.study import ResultTable
from kickctl.study.common import REGIMENS, render
from tests.support.markdown_check import check_markdown
from tests.support.paths import ROOT


def _table(n, rng):
    rows = []
    for e in rng.permutation(n):  # the table's order is not the episodes' order
        rows.append({"cell": "00-x", "episode": int(e), "converged": bool(e % 3), "evaluated": True, "curve": {},
                     "trials_total": float(20 + 7 * e), "mean_error": float(rng.uniform(0.03, 0.08)),
                     "worst_error": float(rng.uniform(0.1, 0.4))})
    return ResultTable(rows)


def test_each_task_runs_its_default_regimen_and_the_folders_differ_by_task_and_seed():
    for task, regimen, _, _ in gse.TASKS:
        spec = gse.study(regimen, gse.SEED, 20)
        assert [Path(c.regimen) for c in spec.sweep_cells()] == [REGIMENS / regimen]
        assert spec.fingerprint()["hash"] != gse.study(regimen, gse.SEED + 1, 20).fingerprint()["hash"]
        assert gse.folder(task, 1) != gse.folder(task, 2)
    assert len({gse.folder(task, 1) for task, *_ in gse.TASKS}) == len(gse.TASKS)




def test_nothing_refers_to_the_retired_baseline_but_as_a_tagged_record():
    assert not (ROOT / "benchmarks" / "gp_baseline.py").exists()
    assert not (ROOT / "benchmarks" / "gp_baseline_swap.py").exists()
    for path in [*(ROOT / "benchmarks").glob("*.py"), *(ROOT / "kickctl" / "studies").glob("*.py"),
                 *(ROOT / "tests").glob("*.py")]:
        if path.name != "test_gp_sample_efficiency_report.py":
            assert "import gp_baseline" not in path.read_text(), path


def test_the_sections_numbers_are_the_rows_and_the_text_is_well_formed_markdown(tmp_path):
    rng = np.random.default_rng(11)
    n = 8
    table = _table(n, rng)
    sec = gse.task_section("rolling", "one-stage-gp.yaml", tmp_path / "a", table, "m", 1.0)
    rows = table.rows()
    cells = [c.strip() for c in sec["rows"][0].strip("|").split("|")]
    assert cells[0] == "today's (`kickctl.learning.gp`)"
    assert cells[1] == f"{sum(r['converged'] for r in rows)}/{n}"
    for (metric, _, _), cell in zip(gse.METRICS, cells[2:]):
        values = np.array([r[metric] for r in rows])
        mean, se, median = (float(v) for v in re.fullmatch(r"(\S+) ± (\S+) \((\S+)\)", cell).groups())
        assert mean == pytest.approx(values.mean(), rel=5e-3)  # 3 significant digits
        assert se == pytest.approx(values.std(ddof=1) / np.sqrt(n), rel=5e-2)  # 2
        assert median == pytest.approx(np.median(values), rel=5e-3)
    text = render(TEMPLATES / "gp-sample-efficiency.md.j2", cmd="kickctl study run gp-sample-efficiency", now="now",
                  seed=4646, episodes=n, backend="PyBullet", tasks=[sec, sec])
    # today's table per task, and the recorded comparison's four tables
    assert len(check_markdown(text)) == 2 + 4 and "root seed 4646" in text and "gp-baseline-retired" in text
    assert text.count(sec["rows"][0]) == 2


def test_the_recorded_comparison_is_the_one_the_docs_quote():
    """The baseline's figures, measured at tag gp-baseline-retired, are quoted in the template verbatim as
    docs/gp-sample-efficiency.md recorded them (no row of the baseline is computed any more)."""
    template = (TEMPLATES / "gp-sample-efficiency.md.j2").read_text()
    doc = (ROOT / "docs" / "gp-sample-efficiency.md").read_text()
    # the quoted section, after today's (whose rows the study computes, and a rerun changes)
    head = "## Against the model before issue 19"
    assert doc.count(head) == 1 and template.count(head) == 1
    quoted = r"\| (today's|before issue 19|trials|mean error|mean worst)"
    recorded = [line for line in doc.split(head)[1].splitlines() if re.match(quoted, line)]
    assert len(recorded) == 4 + 6
    for line in recorded:
        assert line in template, line
