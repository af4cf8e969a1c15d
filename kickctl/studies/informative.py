"""Informative conditions with the forward model's posterior against the rolling default's spread goals: the
worst case (docs/informative.md).

It writes docs/informative.md from the runs it makes (a finished study is reused, a stopped one resumed, both
only when the fingerprint of the resolved cells matches: :mod:`kickctl.study`)::

    kickctl study run informative --jobs 2 --out /work/runs-20 --doc docs/informative.md

Two studies of the rolling default ``one-stage-gp.yaml`` on PyBullet: the choice (``goal_sampling`` spread or
informative x ``goal_candidates`` 8 or 32, 10 episodes each on root seed 8081, picked by the mean worst-case
evaluation error) and the check (the default against the pick, 20 episodes each on root seed 9091, which chose
nothing and is used by no other report). The prose is ``templates/informative.md.j2``.
"""

from __future__ import annotations

from pathlib import Path

from kickctl.comparison import rank_test
from kickctl.format import fmt_mean, fmt_p
from kickctl.studies import TEMPLATES
from kickctl.study import Cell, Study, run_study
from kickctl.study.common import command, regimen, render, stamp, stderr_log, summary_line, write_doc

NAME = "informative"
DOC = "informative.md"
REGIMEN = regimen("one-stage-gp.yaml")
TUNE_SEED, TUNE_EPISODES = 8081, 10
HELD_SEED, HELD_EPISODES = 9091, 20
RULES = (("spread", 8), ("spread", 32), ("informative", 8), ("informative", 32))


def _cell(rule: str, k: int) -> Cell:
    return Cell(REGIMEN, (("stages.0.goal_sampling", rule), ("stages.0.goal_candidates", str(k))))


def tune_study(episodes: int = TUNE_EPISODES) -> Study:
    return Study(cells=tuple(_cell(r, k) for r, k in RULES), seed=TUNE_SEED, episodes=episodes)


#: the rolling default's goal rule, and the one ``one-stage-gp-informative.yaml`` holds (an earlier pick)
DEFAULT_RULE, VARIANT_RULE = ("spread", 8), ("informative", 32)


def held_study(chosen: tuple[str, int], episodes: int = HELD_EPISODES) -> Study:
    """The check: the default against the pick, or, when the pick is the default's own rule, against the
    variant regimen's rule."""
    other = VARIANT_RULE if tuple(chosen) == DEFAULT_RULE else tuple(chosen)
    return Study(cells=(_cell(*DEFAULT_RULE), _cell(*other)), seed=HELD_SEED, episodes=episodes)


RULE_KEYS = ("stages.0.goal_sampling", "stages.0.goal_candidates")


def rows(spec: Study, table, keys: tuple[str, ...] = RULE_KEYS) -> tuple[list[str], list]:
    """The table rows of a study, one column per override key in ``keys`` (the first cell is the baseline of
    the p values), and its cells' tables."""
    by = table.by_cell()
    tables = [by[c.name] for c in spec.sweep_cells()]
    out = []
    for c, t in zip(spec.cells, tables):
        o = dict(c.overrides)
        p = "" if t is tables[0] else fmt_p(rank_test(tables[0].values("worst_error"), t.values("worst_error")))
        out.append("| " + " | ".join(o[k] for k in keys) + f" | {sum(bool(v) for v in t.column('converged'))}/{len(t)} | "
                   f"{fmt_mean(t.describe('trials_total'), 3, se_digits=2, median=True)} | "
                   f"{fmt_mean(t.describe('mean_error'), 3, se_digits=2, median=True)} | "
                   f"{fmt_mean(t.describe('worst_error'), 3, se_digits=2, median=True)} | {p} |")
    return out, tables


def least_worst(tables) -> int:
    """The index of the cell with the least mean worst-case error (the first among equals)."""
    return min(range(len(tables)), key=lambda i: (tables[i].describe("worst_error")["mean"], i))


def pick(spec: Study, tables) -> tuple[str, int]:
    """The rule with the least mean worst-case error (the first among equals)."""
    o = dict(spec.cells[least_worst(tables)].overrides)
    return o["stages.0.goal_sampling"], int(o["stages.0.goal_candidates"])


def comparison(tables, name: str = "pick", base: str = "default") -> tuple[str, bool]:
    """The check's sentence (the pick, second cell, against the ``base``, first) and how the pick did:
    ``better`` (a lower mean worst-case error, p < 0.05), ``lower`` (lower, not significant) or ``not``."""
    a, b = tables
    w = [t.describe("worst_error")["mean"] for t in tables]
    m = [t.describe("mean_error")["mean"] for t in tables]
    n = [t.describe("trials_total")["mean"] for t in tables]
    pw = rank_test(a.values("worst_error"), b.values("worst_error"))["p"]
    pm = rank_test(a.values("mean_error"), b.values("mean_error"))["p"]
    pt = rank_test(a.values("trials_total"), b.values("trials_total"))["p"]
    med = [t.describe("worst_error")["median"] for t in tables]
    status = "not" if not w[1] < w[0] else ("better" if pw is not None and pw < 0.05 else "lower")
    return (f"On the seed that chose nothing, the {name}'s mean worst-case error is {w[1]:.3g} m against the {base}'s "
            f"{w[0]:.3g} m ({w[1] / w[0]:.2f} times, p {pw:.2g}; medians {med[1]:.3g} and {med[0]:.3g} m), its mean "
            f"error {m[1]:.3g} against {m[0]:.3g} m (p {pm:.2g}), for {n[1]:.3g} against {n[0]:.3g} trials "
            f"(p {pt:.2g}). "), status


def verdict(tables) -> str:
    text, status = comparison(tables)
    if status == "better":
        return text + "The pick lowers the worst case on a seed that chose nothing."
    return text + ("The choice does not hold up on a seed that chose nothing: the rolling default keeps its spread "
                   "goals, and `one-stage-gp-informative.yaml` stays a variant. What the worst case is made of, and "
                   "what would lower it: docs/worst-case.md.")


def verdict_of(tables, chosen: tuple[str, int]) -> str:
    """:func:`verdict`, or, when the choosing seed picked the default's own rule, what the check of the
    variant regimen's rule against it says."""
    if tuple(chosen) != DEFAULT_RULE:
        return verdict(tables)
    text, status = comparison(tables, name="variant")
    head = ("The choosing seed picked the rolling default's own rule (spread goals, 8 candidates): with the "
            "default's variance weight 10, no informative rule lowered the mean worst case there. So the check "
            "runs the rule `one-stage-gp-informative.yaml` holds (informative goals, 32 candidates: this study's "
            "pick when it ran on the earlier variance weight 1) against the default. ")
    if status == "better":
        return head + text + "The variant lowers the worst case on a seed that chose nothing, though no seed chose it."
    tail = ("The rolling default keeps its spread goals. What the worst case is made of, and what would lower it: "
            "docs/worst-case.md.")
    if status == "lower":
        return head + text + ("The variant's mean worst case is lower, but no rank test shows a difference (the "
                              "medians are close: a few episodes make the means). " + tail)
    return head + text + "The variant does not lower it either. " + tail


def describe() -> str:
    """One line: what the study measures."""
    return summary_line(__doc__)


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None) -> Path:
    """Run or reuse the choosing study, then the held-out check, under ``out`` and write the report
    (default ``out/informative.md``)."""
    log = log or stderr_log()
    tune = tune_study()
    res = run_study(tune, out, f"informative-tune-{TUNE_SEED}", jobs=jobs, log=log)
    log(f"choice: {res.how} {res.path}")
    tune_rows, tune_tables = rows(tune, res.table())
    chosen = pick(tune, tune_tables)
    held = held_study(chosen)
    res2 = run_study(held, out, f"informative-check-{HELD_SEED}", jobs=jobs, log=log)
    log(f"check: {res2.how} {res2.path}")
    held_rows, held_tables = rows(held, res2.table())
    text = render(TEMPLATES / "informative.md.j2", cmd=command(NAME, jobs=jobs, out=out), now=stamp([res, res2]),
                  chosen=f"{chosen[0]}, {chosen[1]} candidates",
                  tune={"seed": TUNE_SEED, "episodes": TUNE_EPISODES, "path": res.path, "rows": tune_rows},
                  held={"seed": HELD_SEED, "episodes": HELD_EPISODES, "path": res2.path, "rows": held_rows},
                  verdict=verdict_of(held_tables, chosen))
    return write_doc(text, doc, out, DOC)
