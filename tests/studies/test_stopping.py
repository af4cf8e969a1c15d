"""kickctl.studies.stopping on kickctl.study: its two studies, and its text (templates/stopping.md.j2),
whose numbers are checked against a brute-force recomputation from the rows they come from.

The studies themselves (PyBullet, 20 episodes a cell) are run by hand."""

from __future__ import annotations

import numpy as np

from kickctl.studies import TEMPLATES, stopping
from kickctl.study import ResultTable
from kickctl.study.common import render
from tests.support.markdown_check import check_markdown


def test_each_task_is_its_default_beside_the_same_regimen_with_the_rule():
    for task, prowess, sure, _, _ in stopping.TASKS:
        spec = stopping.study(prowess, sure, 7071, 20)
        fp = spec.fingerprint()
        rules = [c["regimen"].get("stages.0.stop.kind") for c in fp["cells"]]
        assert rules == ["prowess", "predicted-error"], task
        assert fp["hash"] != stopping.study(prowess, sure, 7072, 20).fingerprint()["hash"]


def _table(spec, rng, n=6):
    rows = []
    for c, (lo, hi) in zip(spec.sweep_cells(), ((15, 30), (6, 12))):
        for e in range(n):
            rows.append({"cell": c.name, "episode": e, "regimen": c.regimen, "converged": True, "evaluated": True,
                         "trials_total": int(rng.integers(lo, hi)), "mean_error": float(rng.uniform(0.01, 0.05)),
                         "worst_error": float(rng.uniform(0.05, 0.2)), "success_rate": float(rng.uniform(0.85, 1)),
                         "curve": {}})
    return ResultTable(rows)


def test_the_sections_numbers_are_the_rows_and_the_text_is_well_formed_markdown(tmp_path):
    rng = np.random.default_rng(3)
    sections = []
    for task, prowess, sure, unit, scale in stopping.TASKS:
        spec = stopping.study(prowess, sure, 7071, 6)
        table = _table(spec, rng)
        sec = stopping.task_section(task, spec, tmp_path / task, table, unit, scale)
        a, b = (table.cell(c.name) for c in spec.sweep_cells())
        trials_a, trials_b = np.mean(a.values("trials_total")), np.mean(b.values("trials_total"))
        assert sec["fewer"] == f"{1 - trials_b / trials_a:.0%}"
        assert sec["ratio"] == f"{np.mean(b.values('mean_error')) / np.mean(a.values('mean_error')):.2f}"
        assert sec["success"] == f"{np.mean(b.values('success_rate')):.0%}"
        assert f"{np.mean(a.values('mean_error')) * scale:.3g} ± " in sec["rows"][0]
        sections.append(sec)
    text = render(TEMPLATES / "stopping.md.j2", cmd="kickctl study run stopping", now="now", seed=7071, episodes=6,
                  tasks=sections)
    tables = check_markdown(text)
    assert len(tables) == 2 and "## History" in text and "root seed 7071" in text
