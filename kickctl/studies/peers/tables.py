"""The peers study's Markdown sections and lines, each made from the gathered cells: a task's curves
and tables, the wins, the default's pick, the targets, the peers' targets, the why, the held-out defaults."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from kickctl.format import fmt_mean, fmt_p
from kickctl.studies.peers.cells import (CHECKPOINTS, CREPS_BUDGET, METHODS, TABLE_AT, Method, TaskDef, at_checkpoint,
                                         cell_grid, censored_median, last_trial, to_levels, tuned)
from kickctl.study.common import HELDOUT_SEED, flow as _flow, regimen

__all__ = ["heldout_lines", "task_section", "wins_lines", "PICK_AT", "pick_score", "cell_regimen", "same_regimen",
           "pick_lines", "targets_lines", "PEERS_21", "PEER_FACTOR", "STAND_AT", "peer_targets_lines", "why_lines"]


def heldout_lines(tasks, sweep_path: Path, args) -> dict:
    """The default regimens against their LWR regimens on HELDOUT_SEED: final evaluations (the
    template's ``heldout``: seed, sweep, table rows)."""
    from kickctl.comparison import describe, rank_test
    from kickctl.runs import Run
    from kickctl.runs import open_sweep

    sweep = open_sweep(sweep_path)
    cells = sweep.record["cells"]  # (default, LWR) pairs, one per task, in HELDOUT_TASKS order

    def values(c: dict) -> dict:
        run = Run.open(sweep.path / c["run"])
        s = [run.episode_summary(e) or {} for e in range(run.episodes())]
        ev = [run.evaluation(e) or {} for e in range(run.episodes())]
        return {"trials": [x.get("trials_total") for x in s], "mean": [x.get("mean_error") for x in ev],
                "worst": [x.get("worst_error") for x in ev], "success": [x.get("success_rate") for x in ev],
                "converged": sum(bool(x.get("converged")) for x in s), "n": len(s)}

    lines = []
    for task, pair in zip(tasks, zip(cells[::2], cells[1::2])):
        unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
        d, b = (values(c) for c in pair)
        for c, v in zip(pair, (d, b)):
            p = "" if v is b else ", ".join(fmt_p(rank_test(d[m], b[m])) for m in ("trials", "mean", "worst"))
            lines.append(f"| `{Path(c['regimen']).name}` ({task.label}) | "
                         f"{v['converged']}/{v['n']} | {fmt_mean(describe(v['trials']), 4, se_digits=2, median=True)} | "
                         f"{fmt_mean(describe(v['mean']), 3, se_digits=2, median=True, scale=scale)} {unit} | {fmt_mean(describe(v['worst']), 3, se_digits=2, median=True, scale=scale)} {unit} | "
                         f"{np.mean(v['success']):.0%} | {p} |")
    return {"seed": HELDOUT_SEED, "sweep": sweep.path, "rows": lines}


def _level_text(vals: list[int | None], above: int) -> str:
    reached = [v for v in vals if v is not None]
    if not vals:
        return "-"
    med = censored_median(vals, above)
    q25, q75 = np.percentile([above if v is None else v for v in vals], [25, 75])
    fmt = (lambda x: f">{above - 1}" if x >= above else f"{x:.0f}")
    return f"{fmt(med)} [{fmt(q25)}, {fmt(q75)}], {len(reached)}/{len(vals)} reached"


def task_section(task: TaskDef, cells: dict[str, dict], img: Path, report: Path, lines: list[str]) -> dict:
    """The learning curves, tables and tests of one task; returns what the targets need."""
    from kickctl.comparison import censored_rank_test, describe, rank_test
    from kickctl.plots import curves_figure

    names = [f"{task.key}-{m.key}" for m in METHODS if f"{task.key}-{m.key}" in cells]
    labels = {f"{task.key}-{m.key}": m.label for m in METHODS}
    runs = [cells[n]["run"] for n in names]
    fig = curves_figure(runs, img / f"{task.key}-curves.png", labels=[labels[n] for n in names],
                        levels=task.levels, title=f"{task.label}: evaluation mean error against trials")
    unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
    lines += [f"## {task.label} (`{task.regimen}`)", "",
              f"![{task.label}: median and IQR over episodes of the evaluation mean error after t trials]"
              f"({os.path.relpath(fig, report.parent)})", ""]
    # episodes and trials
    lines += ["| method | episodes | converged (its own stopping rule) | trials run: mean ± s.e. (median) | "
              "wall time of training: mean per episode (s) |", "|---|---|---|---|---|"]
    for n in names:
        s = cells[n]["summaries"]
        lines.append(f"| {labels[n]} | {len(s)} | {sum(bool(x.get('converged')) for x in s)}/{len(s)} | "
                     f"{fmt_mean(describe([x.get('trials_total') for x in s]), 4, se_digits=2, median=True)} | "
                     f"{np.mean([x.get('wall_time') or 0 for x in s]):.1f} |")
    lines.append("")
    for metric, what in (("mean_error", "evaluation mean error"), ("worst_error", "evaluation worst-case error")):
        lines += [f"{what.capitalize()} ({unit}) after t trials: mean ± s.e. (median) over episodes; "
                  f"p: Mann-Whitney U against LWR, two-sided.", "",
                  "| method | " + " | ".join(f"t = {t}" for t in TABLE_AT) + " |",
                  "|---|" + "---|" * len(TABLE_AT)]
        lwr = cells.get(f"{task.key}-lwr")
        for n in names:
            row = []
            for t in TABLE_AT:
                v = at_checkpoint(cells[n], t, metric)
                txt = fmt_mean(describe(v), 3, se_digits=2, median=True, scale=scale)
                if lwr is not None and n != f"{task.key}-lwr" and v:
                    txt += f", p {fmt_p(rank_test(v, at_checkpoint(lwr, t, metric)))}"
                row.append(txt)
            lines.append(f"| {labels[n]} | " + " | ".join(row) + " |")
        lines.append("")
    # trials to the levels
    lv = {n: to_levels(cells[n], task.levels) for n in names}
    tops = {n: max(last_trial(c) for c in cells[n]["curves"] if c) + 1 for n in names}
    lines += [f"Trials to reach a mean evaluation error of {' and '.join(f'{l * scale:g} {unit}' for l in task.levels)}: "
              "the first checkpoint at or below the level, median [IQR] over episodes and how many reached it "
              "(an episode that never did counts as more than its last checkpoint); p: Mann-Whitney U against LWR "
              "with those episodes tied above every reached value.", "",
              "| method | " + " | ".join(f"to {l * scale:g} {unit}" for l in task.levels) + " |", "|---|---|---|"]
    for n in names:
        row = []
        for level in task.levels:
            txt = _level_text(lv[n][level], tops[n])
            if n != f"{task.key}-lwr" and f"{task.key}-lwr" in lv:
                above = max(tops[n], tops[f"{task.key}-lwr"])
                txt += f", p {fmt_p(censored_rank_test(lv[n][level], lv[f'{task.key}-lwr'][level], above))}"
            row.append(txt)
        lines.append(f"| {labels[n]} | " + " | ".join(row) + " |")
    lines.append("")
    return {"names": names, "labels": labels, "levels": lv, "tops": tops}


def wins_lines(task: TaskDef, cells: dict, info: dict) -> list[str]:
    """Every checkpoint 25..400 at which a peer's median mean error is below LWR's, with the gap and p."""
    from kickctl.comparison import rank_test

    lwr = cells.get(f"{task.key}-lwr")
    if lwr is None:
        return []
    unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
    out = []
    for n in info["names"]:
        if n == f"{task.key}-lwr":
            continue
        wins = []
        for t in [t for t in CHECKPOINTS if 25 <= t <= 400]:
            a, b = at_checkpoint(cells[n], t), at_checkpoint(lwr, t)
            if a and b and np.median(a) < np.median(b):
                wins.append(f"t = {t}: {np.median(a) * scale:.3g} vs {np.median(b) * scale:.3g} {unit}, "
                            f"{1 - np.median(a) / np.median(b):.0%} lower, p {fmt_p(rank_test(a, b))}")
        if wins:
            out.append(f"{info['labels'][n]} has the lower median evaluation mean error at " + "; ".join(wins))
    return out


#: The checkpoints the default learner is picked on (and the targets' "every checkpoint" runs over).
PICK_AT = tuple(t for t in CHECKPOINTS if 25 <= t <= 400)


def pick_score(cell: dict) -> float:
    """The mean over PICK_AT of log10 of the median (over episodes) evaluation mean error: lower is
    better. The tuning table's score (docs/peers-tuning.md), on the report's episodes."""
    meds = [float(np.median(v)) for t in PICK_AT if (v := at_checkpoint(cell, t))]
    return float(np.mean(np.log10(meds))) if meds else math.inf


def cell_regimen(task: TaskDef, m: Method):
    """The regimen of ``m``'s cell for ``task`` without the report's budget cap (what it changes)."""
    from kickctl.regimen import load_regimen

    sets = [f"{k}={v}" for k, v in cell_grid(task, tuned(task, m), CREPS_BUDGET) if k != "budget"]
    return load_regimen(regimen(task.regimen), sets)


def same_regimen(a, b) -> list[str]:
    """The top-level fields in which regimens ``a`` and ``b`` differ (their descriptions aside)."""
    da, db = a.model_dump(mode="json"), b.model_dump(mode="json")
    return [k for k in sorted(set(da) | set(db)) if k != "description" and da.get(k) != db.get(k)]


def pick_lines(task: TaskDef, cells: dict, info: dict) -> tuple[str, list[str]]:
    """The method the evidence picks for ``task`` (lowest pick_score), and the report's lines on it:
    every method's score, and whether the regimen shipped as the task's default is that cell's."""
    from kickctl.regimen import load_regimen

    unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
    scores = {n: pick_score(cells[n]) for n in info["names"]}
    ours = min(scores, key=scores.get)
    method = tuned(task, next(m for m in METHODS if f"{task.key}-{m.key}" == ours))
    med = {n: float(np.median(at_checkpoint(cells[n], 100) or [math.nan])) for n in info["names"]}
    ranked = sorted(scores, key=scores.get)
    margin = scores[ranked[1]] - scores[ranked[0]] if len(ranked) > 1 else math.inf
    lines = [f"* **{task.label}**: " + "; ".join(
        f"{info['labels'][n]} {scores[n]:.3f} (median at t = 100: {med[n] * scale:.3g} {unit})"
        for n in ranked) + f". Picked: **{info['labels'][ours]}**"
        + (f", ahead of {info['labels'][ranked[1]]} by {margin:.3f}: a factor of {10 ** margin:.3f} in median "
           "error, averaged over the checkpoints" if len(ranked) > 1 else "") + "."]
    if task.default:
        diff = same_regimen(load_regimen(regimen(task.default)), cell_regimen(task, method))
        lines.append(f"  `{task.default}`, the task's default regimen, is "
                     + ("that cell's regimen (`" + task.regimen + "` with "
                        + (f"`learner: {_flow(method.learner)}`" if method.learner else "its learner")
                        + "".join(f", `stages.0.{k}: {v}`" for k, v in method.stage) + "), "
                        "so its trials are the cell's, episode for episode (up to the smaller of the two budgets)." if not diff else
                        f"**not** that cell's regimen: it differs in {', '.join(diff)}."))
    return ours, lines


def targets_lines(task: TaskDef, cells: dict, info: dict, ours: str) -> list[str]:
    """The issue's targets for ``ours`` (the task's default learner's cell) against every other method."""
    unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
    level = task.levels[1]
    rows = []
    name = info["labels"][ours]

    def med(n):
        vals = info["levels"][n][level]
        return censored_median(vals, info["tops"][n]), sum(v is None for v in vals)

    m_ours, missed = med(ours)
    peers = [n for n in info["names"] if n != ours]
    for n in peers:
        m, miss = med(n)
        factor = 20 if n.endswith("-creps") else 2
        ratio = m / m_ours
        censored = " (a lower bound: the median episode never reached it)" if miss * 2 >= len(info["levels"][n][level]) else ""
        rows.append(f"| {task.label}: {name} reaches {level * scale:g} {unit} in >= {factor}x fewer trials than "
                    f"{info['labels'][n]} | {factor}x | {ratio:.2g}x{censored} "
                    f"(median {m_ours:.0f}{' (not reached)' if missed * 2 >= len(info['levels'][ours][level]) else ''} "
                    f"vs {m:.0f}) | {'met' if ratio >= factor else '**not met**'} |")
    bad = []
    for n in peers:
        for t in PICK_AT:
            a, b = at_checkpoint(cells[n], t), at_checkpoint(cells[ours], t)
            if a and b and np.median(b) > np.median(a):
                bad.append(f"{info['labels'][n]} at {t} ({np.median(b) * scale:.3g} vs {np.median(a) * scale:.3g} {unit})")
    rows.append(f"| {task.label}: {name}'s median error no worse than any other method's at every checkpoint "
                f"25-400 | all | {'every one' if not bad else 'worse than ' + ', '.join(bad)} | "
                f"{'met' if not bad else '**not met**'} |")
    return rows


#: Issue 21: the default reaches the task's finer level in at most 1/PEER_FACTOR of the trials of the better
#: of these peers (rolling task); its median error is no worse than either's at every checkpoint 25-400
#: (rolling) or at STAND_AT (stand).
PEERS_21, PEER_FACTOR, STAND_AT = ("botorch", "gpreps"), 1.5, (15, 25)


def peer_targets_lines(task: TaskDef, cells: dict, info: dict, ours: str) -> list[str]:
    """Issue 21's targets for ``ours`` against BoTorch and GPREPS (rows of the targets table)."""
    from kickctl.comparison import rank_test

    unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
    peers = [f"{task.key}-{k}" for k in PEERS_21 if f"{task.key}-{k}" in cells]
    if not peers:
        return []
    name, rows = info["labels"][ours], []
    if task.key != "stand":
        level = task.levels[1]
        med = {n: censored_median(info["levels"][n][level], info["tops"][n]) for n in (ours, *peers)}
        best = min(peers, key=med.get)
        ratio = med[best] / med[ours]
        rows.append(f"| {task.label}: {name} reaches {level * scale:g} {unit} in <= 1/{PEER_FACTOR:g} of the trials of "
                    f"the better of {' and '.join(info['labels'][p] for p in peers)} | {PEER_FACTOR:g}x | "
                    f"{ratio:.2g}x (median {med[ours]:.0f} vs {info['labels'][best]}'s {med[best]:.0f}) | "
                    f"{'met' if ratio >= PEER_FACTOR else '**not met**'} |")
    at = PICK_AT if task.key != "stand" else STAND_AT
    for n in peers:
        bad = []
        for t in at:
            a, b = at_checkpoint(cells[n], t), at_checkpoint(cells[ours], t)
            if a and b and np.median(b) > np.median(a):
                bad.append(f"{t} ({np.median(b) * scale:.3g} vs {np.median(a) * scale:.3g} {unit}, "
                           f"p {fmt_p(rank_test(b, a))})")
        where = "every checkpoint 25-400" if task.key != "stand" else "t = " + " and ".join(map(str, at))
        rows.append(f"| {task.label}: {name}'s median evaluation error no worse than {info['labels'][n]}'s at {where} | "
                    f"all | {'every one' if not bad else 'worse at ' + ', '.join(bad)} | {'met' if not bad else '**not met**'} |")
    return rows


def why_lines(task: TaskDef, cells: dict, info: dict, ours: str) -> list[str]:
    """For each trials target not met, what bounds it, measured: how many episodes of each method reach
    the level already at the first checkpoint (the demonstrations and a few trials, where no method can
    be faster), and the two medians."""
    unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
    level, first = task.levels[1], CHECKPOINTS[0]
    out = []

    def med(n):
        return censored_median(info["levels"][n][level], info["tops"][n])

    def at_first(n):
        vals = info["levels"][n][level]
        return sum(v == first for v in vals), sum(v is not None for v in vals), len(vals)

    demos = [sum(r.kind == "demo" for r in sorted(cells[ours]["run"].trials(i), key=lambda r: r.trial)[:first])
             for i in range(len(cells[ours]["curves"]))] if "run" in cells[ours] else []
    demo_txt = f" ({int(np.median(demos))} of them demonstrations)" if demos else ""
    for n in info["names"]:
        if n == ours:
            continue
        factor = 20 if n.endswith("-creps") else 2
        m, mo = med(n), med(ours)
        if m / mo >= factor:
            continue
        k, reached, total = at_first(n)
        ko, reached_o, total_o = at_first(ours)
        lo, lp = info["labels"][ours], info["labels"][n]
        if 2 * reached_o < total_o:
            out.append(f"{task.label}, {lo} against {lp} ({factor}x not met): fewer than half the episodes of "
                       f"{lo} reach {level * scale:g} {unit} at all ({reached_o}/{total_o}; {lp}: "
                       f"{reached}/{total}) within their trials (at most {info['tops'][ours] - 1} and "
                       f"{info['tops'][n] - 1}), so its median is no number of trials and no ratio can be "
                       "measured; the error tables above show where each stands instead.")
            continue
        out.append(f"{task.label}, {lo} against {lp} ({factor}x not met): {lo} reaches {level * scale:g} {unit} "
                   f"at a median of {mo:.0f} trials, {lp} at {m:.0f}; at the first checkpoint, t = {first}"
                   f"{demo_txt}, {ko}/{total_o} of {lo}'s episodes and {k}/{total} of {lp}'s have reached it "
                   "already" + (", so the grid cannot show a larger gap" if 2 * k >= total else "")
                   + f"; {reached_o}/{total_o} of {lo}'s and {reached}/{total} of {lp}'s reach it at all.")
    return out
