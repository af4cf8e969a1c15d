"""The paper study's report: its figures and their captions, and ``templates/paper.md.j2`` filled in
with the tables (:mod:`.tables`) and measurements (:mod:`.measures`)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from kickctl.studies import TEMPLATES
from kickctl.studies.paper.cells import (PAPER, STAGED_GP_BUDGET, STAND_CORNER_MARGIN, TUNING_SEED, VARIANTS,
                                         SweepPlan, stand_paper_points)
from kickctl.studies.paper.tables import (HELDOUT_PAIRS, TUNED_PAIRS, _get, _minutes, _val, claims_lines,
                                          default_lines, kick_bins, main_table, seed_lines, spending_lines,
                                          stage_evidence, stand_paper_lines, sweep_lines, target_lines, tests_lines)
from kickctl.study.common import regimen, render

__all__ = ["figures_of", "CAPTIONS", "write_report"]


def _evaluation_text() -> str:
    from kickctl.regimen import load_regimen

    parts = []
    for name, path in (("rolling", "regimens/paper-4stage.yaml"), ("stand", "regimens/stand-kick.yaml")):
        ev = load_regimen(regimen(path)).evaluation
        parts.append(f"{name}: {ev.conditions} {ev.mode} conditions over the x0 range and the goal mouth "
                     f"kept {ev.margin:g} m inside its edges, success within {ev.tolerance:g} m, "
                     f"seed {ev.seed}")
    return "; ".join(parts)


def figures_of(tuned: list[dict], heldout: list[dict], img: Path) -> dict[str, str]:
    """The report's figures (kickctl.plots), by caption key."""
    from kickctl.plots import box_figure, goals_figure, kicks_figure, learned_figure

    figures: dict[str, str] = {}

    def boxes(rows, task, name, title):
        refs = {"trials_total": PAPER[task]["trials"], "mean_error": PAPER[task]["mean_error"],
                "worst_error": PAPER[task]["worst_error"]}
        figures[name] = str(box_figure([r["run"] for r in rows], img / f"{name}.png",
                                       names=[r["variant"].key for r in rows], references=refs,
                                       reference_label="paper", title=title))

    for task, prefix in (("rolling", "rolling"), ("stand", "stand")):
        rows = [r for r in tuned if r["variant"].task == task]
        if rows:
            boxes(rows, task, f"{prefix}-box", f"{task} task, seed {rows[0]['plan'].seed}")
            figures[f"{prefix}-curves"] = str(learned_figure(
                [r["run"] for r in rows], img / f"{prefix}-curves.png", names=[r["variant"].key for r in rows],
                reference=PAPER[task]["trials"], reference_label="paper's mean", title=f"{task} task"))
        rows = [r for r in heldout if r["variant"].task == task]
        if rows:
            boxes(rows, task, f"heldout-{prefix}-box", f"{task} task, held-out seed {rows[0]['plan'].seed}")
    for key in ("paper-4stage-improved", "paper-4stage", "one-stage-improved", "one-stage-gp",
                "stand-kick-noisy-improved", "stand-kick-noisy-gp"):
        r = _get(tuned, key)
        if r is not None and (p := kicks_figure(r["run"], img / f"{key}-goal.png", name=key)) is not None:
            figures[f"{key}-goal"] = str(p)
    r = _get(tuned, "paper-4stage-improved")
    if r is not None and (p := goals_figure(r["run"], 0, img / "paper-4stage-improved-training.png")):
        figures["paper-4stage-improved-training"] = str(p)
    return figures


CAPTIONS = (
    ("rolling-box", "Rolling task, seed 0: trials to learn and evaluation errors per episode (red: the paper's mean)."),
    ("heldout-rolling-box", "The same for the held-out seed's rolling rows."),
    ("rolling-curves", "Rolling task, seed 0: fraction of episodes that have learned every stage by trial t."),
    ("paper-4stage-improved-goal", "Rolling task, improved regimen (seed 0): Figure-1-style view of the last stage "
                                   "(evaluation goals and where the ball crossed the goal plane, every episode)."),
    ("paper-4stage-goal", "The same for the as-specified regimen."),
    ("one-stage-improved-goal", "The same for the one-stage improved regimen."),
    ("one-stage-gp-goal", "The same for the rolling task's default (one stage, the GP forward model)."),
    ("paper-4stage-improved-training", "The paper's Figure 1 proper: the last stage's training goals (x) and "
                                       "the kicks at them (o), episode 0 of the improved four-stage regimen."),
    ("stand-box", "Stand task, seed 0: trials and errors per episode."),
    ("heldout-stand-box", "The same for the held-out seed's stand rows."),
    ("stand-curves", "Stand task, seed 0: learning curves."),
    ("stand-kick-noisy-improved-goal", "Stand task with tracker noise, improved regimen (seed 0): goals and crossings."),
    ("stand-kick-noisy-gp-goal", "The same for the stand task's default (the GP forward model)."),
)


def write_report(tuned: list[dict], heldout: list[dict], plans: list[SweepPlan], sweeps: dict[str, dict], args,
                 figures: dict[str, str], started: str, report: Path, sens: list[str]) -> str:
    """docs/results.md's text: templates/paper.md.j2 filled in."""
    rel = lambda p: os.path.relpath(p, report.parent)  # noqa: E731
    cmd = args.cmd
    results = tuned + heldout
    walls = [s["paper"].get("train_wall", math.nan) + s["paper"].get("eval_wall", math.nan) for s in sweeps.values()]
    stand_pts = stand_paper_lines(results)
    pts = ""
    if stand_pts:
        from kickctl.tasks import get_task

        pts = ", ".join(f"({y:g}, {z:g})" for y, z in stand_paper_points(get_task("stand")))
    imp = _get(tuned, "paper-4stage-improved")
    small = ""
    if imp and imp["stats"]["episodes"] > 8:
        rows = imp["stats"]["per_episode"]
        first = rows[:8]
        small = (f"* Small samples mislead: the first 8 episodes of `paper-4stage-improved` (the ones the "
                 f"experiments saw) took {np.mean([x['trials_total'] for x in first]):.0f} trials on average "
                 f"with mean error {np.mean([x['mean_error'] for x in first if x['mean_error'] is not None]):.2f} m; "
                 f"all {len(rows)} took {_val(imp, 'trials_total'):.0f} and {_val(imp, 'mean_error'):.2f} m. "
                 "The four-stage regimen's trial counts have a long tail (the IQR column), from goals the "
                 "height and width stages give up at their goal budget.")
    text = render(
        TEMPLATES / "paper.md.j2", cmd=cmd.strip(), started=started, backend=args.backend or "each regimen’s own, pybullet",
        cores=os.cpu_count(), n_sweeps=len(plans), out=args.out, n_cells=sum(len(p.rows) for p in plans),
        jobs=args.jobs, wall=_minutes(sum(walls)),
        only=", ".join(f"`{k}`" for k in args.only) if args.only else "",
        left=", ".join(f"`{v.key}`" for v in VARIANTS if v.key not in (args.only or ())) or "none",
        tuning_seed=TUNING_SEED, heldout_seed=args.heldout_seed,
        episodes=", ".join(f"`{r['variant'].key}` {r['stats']['episodes']}" for r in tuned),
        episodes_rolling=args.episodes_rolling, episodes_ablation=args.episodes_ablation,
        episodes_stand=args.episodes_stand, episodes_heldout=args.episodes_heldout, evaluation=_evaluation_text(),
        tuned_table=main_table(tuned), heldout_table=main_table(heldout) if heldout else [],
        rows="; ".join(f"`{r['variant'].key}` ({Path(r['variant'].regimen).name}) {r['variant'].note}" for r in tuned),
        paper_trials=PAPER["rolling"]["trials"], stand_points=stand_pts, corner_margin=STAND_CORNER_MARGIN,
        points=pts, targets=target_lines(heldout, sweeps), tuned_tests=tests_lines(tuned, TUNED_PAIRS),
        heldout_tests=tests_lines(heldout, HELDOUT_PAIRS) if heldout else [],
        seed_tests=seed_lines(tuned, heldout) if heldout else [], what_ran=sweep_lines(plans, sweeps, results, args),
        figures=[(rel(figures[key]), cap) for key, cap in CAPTIONS if key in figures],
        claims=claims_lines(tuned, heldout), defaults=default_lines(tuned, heldout),
        spending=spending_lines(tuned, heldout),
        staged_gp_budget=STAGED_GP_BUDGET, stages=stage_evidence(results), sensitivity=sens,
        kick_bins=kick_bins(tuned), small_samples=small)
    return text
