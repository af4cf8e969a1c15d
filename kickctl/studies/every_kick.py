"""Every kick counts (issue 36): where the default regimens' trials go, per goal and per episode, before and after the reach rule, the length-scale prior and the rolling task's goal budget, on seeds that chose nothing (docs/every-kick.md).

Usage::

    kickctl study run every-kick --jobs 2 --out runs/every-kick --doc docs/every-kick.md   # 16 episodes a cell
    kickctl study run every-kick --out /tmp/ek --option quick=true                       # smoke run

Four parts, each a set of studies (:mod:`kickctl.study`: a study per root seed, every cell on the same episode
seeds), evaluated with each regimen's own evaluation; all but the third train on the PyBullet backend:

* **Tuning** (root seeds :data:`TUNING_SEEDS`): the candidates of :data:`CANDIDATES` on the rolling default
  (``one-stage-gp.yaml``), and before and after on the stand default (``stand-kick-noisy-gp.yaml``). These
  runs chose what the default regimens now ship: the goal budget and the prior.
* **Held-out** (root seeds :data:`HELDOUT_SEEDS`, which chose nothing): each default regimen as it was before
  issue 36's corners work (:data:`BEFORE`: the feasibility rule alone, 60 trials a goal, maximum likelihood)
  and as shipped. The report's claims are these runs'.
* **Against BoTorch** (:data:`BOTORCH`: a root seed that chose nothing, PyBullet and analytic): the rolling
  default as shipped against the same file with only the learner swapped for the contextual-BO peer's, their
  anytime curves at the target's checkpoints.
* **After shipping** (:data:`KNOBS` on the tuning seeds, :data:`KNOB_CHECKS` on the held-out seeds): can a
  setting of the loop reach the targets the shipped defaults miss (:data:`TARGETS`)? Each candidate is a shipped
  default with one or two of its loop's settings changed.

A study folder that exists is reused (finished) or resumed (stopped) when the fingerprint of its resolved
cells is this command's, and refused, naming what differs, otherwise. Statistics come from
:mod:`kickctl.comparison` (spending per goal, Mann-Whitney U), numbers are written by :mod:`kickctl.format`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kickctl.comparison import describe as describe_values, rank_test, trial_spending
from kickctl.format import fmt_mean, fmt_p
from kickctl.studies import TEMPLATES
from kickctl.study import Cell, Study, run_study
from kickctl.study.common import command, regimen, render, stamp, stderr_log, summary_line, write_doc

NAME = "every-kick"
DOC = "every-kick.md"

#: the root seeds that chose the settings (16 episodes each), and the two that chose nothing
TUNING_SEEDS = (3600, 3601, 3602)
HELDOUT_SEEDS = (3603, 3604)
EPISODES = 16
#: trials per episode above which an episode counts as a tail episode (issue 36's target: none)
TAIL = 250

#: each task: its default regimen, its evaluation's unit and metres -> unit
TASKS = {"rolling": ("one-stage-gp.yaml", "m", 1.0), "stand": ("stand-kick-noisy-gp.yaml", "cm", 100.0)}

#: each default regimen as it was before issue 36's corners work (overrides of the shipped file)
BEFORE = {
    "rolling": (("stages.0.reach", "feasibility"), ("stages.0.goal_budget", "60"), ("learner.length_prior", "none")),
    "stand": (("stages.0.reach", "feasibility"), ("learner.length_prior", "none")),
}

#: the rolling default's candidates on the tuning seeds: (cell, what it is, overrides of the shipped file)
CANDIDATES = (
    ("before", "the feasibility rule alone, 60 trials a goal, maximum likelihood", BEFORE["rolling"]),
    ("limits-60", "reach: limits, 60 trials a goal", (("stages.0.goal_budget", "60"), ("learner.length_prior", "none"))),
    ("limits-30", "reach: limits, 30 a goal", (("stages.0.goal_budget", "30"), ("learner.length_prior", "none"))),
    ("limits-20", "reach: limits, 20 a goal", (("learner.length_prior", "none"),)),
    ("limits-30-lognormal", "reach: limits, 30 a goal, log-normal prior", (("stages.0.goal_budget", "30"),)),
    ("shipped", "reach: limits, 20 a goal, log-normal prior (as shipped)", ()),
    ("limits-30-gamma", "reach: limits, 30 a goal, gamma prior",
     (("stages.0.goal_budget", "30"), ("learner.length_prior", "gamma"))),
    ("limits-30-perturbed", "reach: limits, 30 a goal, 5 perturbed demonstrations (scale 0.15) for the backend's",
     (("stages.0.goal_budget", "30"), ("learner.length_prior", "none"),
      ("stages.0.demonstrations", "{perturb: 5, scale: 0.15}"))),
    ("limits-30-informative", "reach: limits, 30 a goal, informative goals (32 candidates)",
     (("stages.0.goal_budget", "30"), ("learner.length_prior", "none"), ("stages.0.goal_sampling", "informative"),
      ("stages.0.goal_candidates", "32"))),
    ("limits-30-w3", "reach: limits, 30 a goal, variance weight 3",
     (("stages.0.goal_budget", "30"), ("learner.length_prior", "none"), ("learner.variance_weight", "3.0"))),
)

#: Issue 36's targets that the shipped defaults miss on the held-out seeds, per task: trials per episode at most,
#: evaluation mean error at most and mean worst case at most (metres; None: no target)
TARGETS = {"rolling": (60, 0.05, 0.25), "stand": (12, 0.016, None)}

#: After shipping: the loop's own settings around each shipped default, on the tuning seeds (cell, what it is,
#: overrides of the shipped file): can a setting of the loop reach :data:`TARGETS`?
KNOBS = {
    "rolling": (
        ("delta-0.15", "the goal attempted once the walk is within 0.15 (normalised) of it, not 0.1",
         (("stages.0.delta", "0.15"),)),
        ("delta-0.2", "within 0.2", (("stages.0.delta", "0.2"),)),
        ("delta-0.3", "within 0.3", (("stages.0.delta", "0.3"),)),
        ("goal-15", "15 trials a goal, not 20", (("stages.0.goal_budget", "15"),)),
        ("goal-10", "10 trials a goal", (("stages.0.goal_budget", "10"),)),
        ("delta-0.2-goal-15", "within 0.2, 15 trials a goal",
         (("stages.0.delta", "0.2"), ("stages.0.goal_budget", "15"))),
        ("prowess-8", "prowess 8, not 10", (("stages.0.prowess", "8"),)),
        ("spread-16", "spread goals from 16 candidates, not 8", (("stages.0.goal_candidates", "16"),)),
        ("delta-0.3-spread-16", "within 0.3, spread from 16 candidates",
         (("stages.0.delta", "0.3"), ("stages.0.goal_candidates", "16"))),
        ("walk-0.1", "walk step 0.1, not 0.05", (("stages.0.walk_step", "0.1"),)),
        ("zero-beat", "the zero-beat loop, not the directed walk", (("stages.0.strategy", "zero-beat"),)),
        ("tolerance-0.25", "training tolerance 0.25 m, not 0.3", (("stages.0.tolerance", "0.25"),)),
        ("calibrated-95", "the calibrated predicted-error stop rule at 95 %, not prowess",
         (("stages.0.stop",
           "{kind: predicted-error, confidence: 0.95, at: tolerance, calibrate: {kicks: 8, level: 0.5}}"),)),
    ),
    "stand": (
        ("prowess-6", "prowess 6, not 8", (("stages.0.prowess", "6"),)),
        ("spread", "spread goals (the farthest of 8 candidates from the memory), not uniform",
         (("stages.0.goal_sampling", "spread"),)),
        ("spread-prowess-6", "spread goals, prowess 6",
         (("stages.0.goal_sampling", "spread"), ("stages.0.prowess", "6"))),
        ("spread-prowess-5", "spread goals, prowess 5",
         (("stages.0.goal_sampling", "spread"), ("stages.0.prowess", "5"))),
        ("spread-prowess-4", "spread goals, prowess 4",
         (("stages.0.goal_sampling", "spread"), ("stages.0.prowess", "4"))),
        ("spread-16-prowess-5", "spread goals from 16 candidates, prowess 5",
         (("stages.0.goal_sampling", "spread"), ("stages.0.goal_candidates", "16"), ("stages.0.prowess", "5"))),
        ("informative-prowess-5", "informative goals, prowess 5",
         (("stages.0.goal_sampling", "informative"), ("stages.0.prowess", "5"))),
        ("delta-0.2", "the goal attempted once the walk is within 0.2 of it, not 0.1", (("stages.0.delta", "0.2"),)),
        ("tolerance-0.03-prowess-5", "training tolerance 3 cm, not 5, prowess 5",
         (("stages.0.tolerance", "0.03"), ("stages.0.prowess", "5"))),
        ("demos-3", "3 of the 5 demonstrations (the middle one and two opposite corners)",
         (("demonstrations", "[{h: [-0.00012, 0.55, 6.40675, 0.56]}, {h: [-0.165, 0.47, 5.7, 0.56]}, "
                             "{h: [0.165, 0.63, 7.7, 0.56]}]"),)),
    ),
}
#: the settings of :data:`KNOBS` run again on the held-out seeds: the points of the tuning frontier nearest the
#: targets, chosen on the tuning seeds' runs alone: rolling's one candidate meeting every target there, its fewest
#: trials at a mean error within the target, and its least worst case at the shipped trials; stand's fewest
#: trials at the shipped error, and its least error
KNOB_CHECKS = {"rolling": ("delta-0.2", "delta-0.2-goal-15", "delta-0.3-spread-16"),
               "stand": ("spread-prowess-5", "spread")}

#: Against BoTorch (issue 36's target): the rolling default as shipped and the same file with only the learner
#: swapped for the contextual-BO peer's (docs/peers.md's BoTorch cell: qUCB), on a root seed that chose nothing,
#: on both backends; the budget caps both at the last checkpoint (a trial up to it does not depend on the budget)
BOTORCH = {"seed": 20261225, "episodes": 8, "checkpoints": (25, 50, 100), "backends": ("pybullet", "analytic"),
           "learner": "{kind: botorch, acquisition: qucb}"}

#: ``quick``: the smoke run's sizes (analytic backend, 2 episodes, one seed each, a short budget)
QUICK = {"backend": "analytic", "episodes": 2, "budget": 60}


def describe() -> str:
    """One line: what the study measures."""
    return summary_line(__doc__)


#: what a task's cells add on the analytic backend (a smoke run): the stand default's tracker noise is an
#: option of the PyBullet backend's (the analytic backend's is ``noise``), and its demonstrations are kicks
#: in the PyBullet backend's h space (the analytic stand's own are its backend's)
ANALYTIC = {"rolling": (), "stand": (("backend_options", "{noise: 0.007}"), ("demonstrations", "{source: backend}"))}


def pair(task: str, analytic: bool = False) -> tuple[Cell, Cell]:
    """The task's two held-out cells: its default regimen as it was before (:data:`BEFORE`) and as shipped
    (``analytic``: with :data:`ANALYTIC`'s overrides too)."""
    path = regimen(TASKS[task][0])
    extra = ANALYTIC[task] if analytic else ()
    return Cell(path, BEFORE[task] + extra, "before"), Cell(path, extra, "shipped")


def studies(tuning: tuple, heldout: tuple, episodes: int, backend: str | None, sets: tuple,
            budget: int | None = None) -> list:
    """(folder, part, task, seed, Study) of every study of the report: per tuning seed the rolling candidates
    and the stand pair, per held-out seed each task's pair; the BoTorch comparison per backend (its "task" is the
    backend; ``budget``: the budget of a smoke run); the loop's settings per tuning seed and their checks per
    held-out seed."""
    rolling = regimen(TASKS["rolling"][0])
    out = []
    for seed in tuning:
        out.append((f"tuning-rolling-{seed}", "tuning", "rolling", seed,
                    Study(tuple(Cell(rolling, o, k) for k, _, o in CANDIDATES), seed=seed, episodes=episodes,
                          backend=backend, sets=sets)))
        out.append((f"tuning-stand-{seed}", "tuning", "stand", seed,
                    Study(pair("stand", backend == "analytic"), seed=seed, episodes=episodes, backend=backend,
                          sets=sets)))
    for seed in heldout:
        for task in TASKS:
            out.append((f"heldout-{task}-{seed}", "heldout", task, seed,
                        Study(pair(task, backend == "analytic"), seed=seed, episodes=episodes, backend=backend,
                              sets=sets)))
    rolling_bo = (Cell(rolling, (), "default"), Cell(rolling, (("learner", BOTORCH["learner"]),), "botorch"))
    at = BOTORCH["checkpoints"] if budget is None else tuple(t for t in BOTORCH["checkpoints"] if t <= budget)
    for b in (BOTORCH["backends"] if backend is None else (backend,)):
        out.append((f"botorch-{b}-{BOTORCH['seed']}", "botorch", b, BOTORCH["seed"],
                    Study(rolling_bo, seed=BOTORCH["seed"], episodes=min(episodes, BOTORCH["episodes"]), backend=b,
                          sets=(f"budget={at[-1] if budget is None else budget}",), checkpoints=at)))
    for part, seeds, chosen in (("knobs", tuning, None), ("knobs-heldout", heldout, KNOB_CHECKS)):
        for seed in seeds:
            for task in TASKS:
                out.append((f"{part}-{task}-{seed}", part, task, seed,
                            Study(knob_cells(task, backend == "analytic", None if chosen is None else chosen[task]),
                                  seed=seed, episodes=episodes, backend=backend, sets=sets)))
    return out


def knob_cells(task: str, analytic: bool = False, names: tuple | None = None) -> tuple[Cell, ...]:
    """The cells of the task's :data:`KNOBS` (only ``names``, if given; ``analytic``: with :data:`ANALYTIC`'s
    overrides after the candidate's)."""
    path = regimen(TASKS[task][0])
    extra = ANALYTIC[task] if analytic else ()
    return tuple(Cell(path, o + extra, k) for k, _, o in KNOBS[task] if names is None or k in names)


def _means(eps: list[dict]) -> tuple[float, float, float]:
    """The pooled episodes' mean trials, mean of their mean errors and mean of their worst cases."""
    return tuple(float(np.mean([e[k] for e in eps])) for k in ("trials", "mean_error", "worst_error"))


def reaching(eps: list[dict], task: str) -> bool:
    """Whether the pooled episodes ``eps`` meet the task's :data:`TARGETS` (:func:`_means`)."""
    (trials, error, worst), (t, e, w) = TARGETS[task], _means(eps)
    return t <= trials and e <= error and (worst is None or w <= worst)


def dominates(eps: list[dict], ref: list[dict]) -> bool:
    """Whether ``eps`` take fewer trials than ``ref`` on average at a mean error and a mean worst case no larger."""
    (t, e, w), (tr, er, wr) = _means(eps), _means(ref)
    return t < tr and e <= er and w <= wr


def episode_facts(run) -> list[dict]:
    """Per episode of ``run``: its trials, the spending of :func:`~kickctl.comparison.trial_spending`, the goals
    found out of reach (by why), kicks sent that the robot refused (training and evaluation) and its
    evaluation's mean and worst error (None if not evaluated)."""
    from kickctl.record import TrialRecord, UnreachableGoal
    from kickctl.runs import read_log

    out = []
    for i in range(run.episodes()):
        entries = read_log(run.trials_path(i))
        trials = [e for e in entries if isinstance(e, TrialRecord)]
        ev = run.evaluation(i) or {}
        kicks = ev.get("conditions") or []
        why: dict[str, int] = {}
        for e in entries:
            if isinstance(e, UnreachableGoal):
                why[e.why] = why.get(e.why, 0) + 1
        out.append({"trials": len(trials), "spending": trial_spending(trials), "unreachable": why,
                    "refused_sent": sum(t.reason in ("limits", "refused") for t in trials),
                    "refused_evaluated": sum(k.get("reason") in ("limits", "refused") for k in kicks),
                    "mean_error": ev.get("mean_error"), "worst_error": ev.get("worst_error")})
    return out


def pooled(facts: dict, folders: list[str], cell: str) -> list[dict]:
    """The :func:`episode_facts` of cell ``cell`` in every study folder of ``folders``, in order."""
    return [f for folder in folders for f in facts[folder][cell]]


def row(label: str, eps: list[dict], scale: float, against: list[dict] | None = None) -> str:
    """A table row: episodes, trials (mean ± s.e. (median), p90, max, tail episodes), evaluation mean and worst
    error; with ``against`` (the reference row's episodes, or an empty list for the reference row itself), two
    more columns: the Mann-Whitney p of the trials and of the mean error against it."""
    n = np.array([e["trials"] for e in eps], float)
    cells = [label, str(len(eps)), fmt_mean(describe_values(n), 3, se_digits=2, median=True),
             f"{np.percentile(n, 90):.0f}", f"{n.max():.0f}", str(int((n > TAIL).sum())),
             fmt_mean(describe_values([e["mean_error"] for e in eps]), 3, se_digits=2, median=True, scale=scale),
             fmt_mean(describe_values([e["worst_error"] for e in eps]), 3, se_digits=2, median=True, scale=scale)]
    if against is not None:
        cells += [fmt_p(rank_test(n, [e["trials"] for e in against])) if against else "-",
                  fmt_p(rank_test([e["mean_error"] for e in eps], [e["mean_error"] for e in against])) if against
                  else "-"]
    return "| " + " | ".join(cells) + " |"


def spending_row(label: str, eps: list[dict]) -> str:
    """A row of the spending table: per episode, each part of the trials (and its share), the goals found out
    of reach, and the refused kicks sent in training / in evaluation (totals)."""
    total = sum(e["trials"] for e in eps) or 1
    s = {k: sum(e["spending"][k] for e in eps) for k in ("demos", "fresh", "first_ok", "reached_more", "given_up")}
    unreach = sum(sum(e["unreachable"].values()) for e in eps)
    box = sum(e["unreachable"].get("box_kicks_miss", 0) for e in eps)
    per = len(eps)
    share = (lambda k: f"{s[k] / per:.1f} ({s[k] / total:.0%})")
    return (f"| {label} | {total / per:.1f} | {share('demos')} | {s['fresh'] / per:.1f} "
            f"({s['first_ok'] / max(s['fresh'], 1):.0%} at the first attempt) | {share('reached_more')} | "
            f"{share('given_up')} | {unreach / per:.2f} ({box / per:.2f} by the box) | "
            f"{sum(e['refused_sent'] for e in eps)} / {sum(e['refused_evaluated'] for e in eps)} |")


def saved_line(before: list[dict], after: list[dict]) -> str:
    """Where the trials an episode saved came from: the change of each part of the spending, per episode."""
    def per(eps, key):
        return sum(e["spending"][key] for e in eps) / len(eps)

    parts = [("demonstrations", "demos"), ("first attempts at fresh goals", "fresh"),
             ("further trials at goals reached", "reached_more"), ("further trials at goals given up", "given_up")]
    total = per(before, "trials") - per(after, "trials")
    return (f"Trials per episode: {per(before, 'trials'):.1f} before, {per(after, 'trials'):.1f} as shipped "
            f"({total:+.1f} saved); by part, before minus after: "
            + "; ".join(f"{label} {per(before, k) - per(after, k):+.1f}" for label, k in parts) + ".")


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None, episodes: int = EPISODES,
        tuning_seeds: list[int] | None = None, heldout_seeds: list[int] | None = None, backend: str | None = None,
        budget: int | None = None, quick: bool = False) -> Path:
    """Run or reuse the report's studies under ``out`` and write docs/every-kick.md (default ``out/every-kick.md``).
    ``quick``: :data:`QUICK`'s sizes and one seed of each part, for a smoke run (options given still win)."""
    log = log or stderr_log()
    given = {"episodes": episodes if episodes != EPISODES else None, "backend": backend, "budget": budget}
    if quick:
        episodes = given["episodes"] or QUICK["episodes"]
        backend, budget = backend or QUICK["backend"], budget or QUICK["budget"]
        tuning_seeds, heldout_seeds = tuning_seeds or list(TUNING_SEEDS[:1]), heldout_seeds or list(HELDOUT_SEEDS[:1])
    tuning = tuple(tuning_seeds or TUNING_SEEDS)
    heldout = tuple(heldout_seeds or HELDOUT_SEEDS)
    sets = () if budget is None else (f"budget={budget}",)
    facts: dict[str, dict[str, list]] = {}
    results, folders, specs = [], {}, {}
    from kickctl.runs import Run

    for folder, part, task, seed, study in studies(tuning, heldout, episodes, backend, sets, budget):
        res = run_study(study, out, folder, jobs=jobs, log=log)
        log(f"{folder}: {res.how} {res.path}")
        results.append(res)
        specs[folder] = study
        folders.setdefault((part, task), []).append(folder)
        facts[folder] = {c.name: episode_facts(Run.open(res.path / c.name)) for c in study.sweep_cells()}

    def rows_of(part: str, task: str, cells, tests: bool = False) -> list[str]:
        scale = TASKS[task][2]
        fs = folders[(part, task)]
        before = pooled(facts, fs, "before")
        return [row(label, pooled(facts, fs, cell), scale,
                     against=None if not tests else ([] if cell == "before" else before)) for cell, label in cells]

    tuning_rows = rows_of("tuning", "rolling", [(k, f"`{k}`: {d}") for k, d, _ in CANDIDATES])
    mean_trials = {k: float(np.mean([e["trials"] for e in pooled(facts, folders[("tuning", "rolling")], k)]))
                   for k in ("before", "limits-60")}
    rule_alone = f"{mean_trials['before']:.1f} trials per episode to {mean_trials['limits-60']:.1f}"
    pair = [("before", "before issue 36's corners work"), ("shipped", "as shipped")]
    sections = []
    for task in TASKS:
        unit = TASKS[task][1]
        fs = folders[("heldout", task)]
        sections.append({
            "task": task, "regimen": TASKS[task][0], "unit": unit, "paths": [str(Path(out) / f) for f in fs],
            "rows": rows_of("heldout", task, pair, tests=True),
            "spending": [spending_row(label, pooled(facts, fs, cell)) for cell, label in pair],
            "saved": saved_line(pooled(facts, fs, "before"), pooled(facts, fs, "shipped")),
            "per_seed": [row(f"root seed {f.rsplit('-', 1)[1]}, {label}", facts[f][cell], TASKS[task][2])
                         for f in fs for cell, label in pair],
            "before": BEFORE[task]})
    def paths_of(part: str) -> list[str]:
        return [str(Path(out) / f) for (p, _), fs in folders.items() if p == part for f in fs]

    botorch = []
    for b in sorted({t for p, t in folders if p == "botorch"}, key=lambda b: BOTORCH["backends"].index(b)):
        folder = folders[("botorch", b)][0]
        botorch.append(botorch_section(out, folder, b, specs[folder].checkpoints))
    knobs = []
    for task in TASKS:
        scale = TASKS[task][2]
        ref = pooled(facts, folders[("tuning", task)], "shipped")
        held_ref = pooled(facts, folders[("heldout", task)], "shipped")
        cand = {k: pooled(facts, folders[("knobs", task)], k) for k, _, _ in KNOBS[task]}
        checks = [k for k, _, _ in KNOBS[task] if k in KNOB_CHECKS[task]]
        held = {k: pooled(facts, folders[("knobs-heldout", task)], k) for k in checks}
        label = {k: f"`{k}`: {d}" for k, d, _ in KNOBS[task]}
        (trials, error, worst), unit = TARGETS[task], TASKS[task][1]
        wanted = f"at most {trials} trials per episode, a mean error of at most {error * scale:g} {unit}"
        if worst is not None:
            wanted += f" and a mean worst case of at most {worst * scale:g} {unit}"
        knobs.append({
            "task": task, "regimen": TASKS[task][0], "unit": unit, "targets": wanted,
            "rows": [row("`shipped`: as shipped", ref, scale, against=[])]
                    + [row(label[k], eps, scale, against=ref) for k, eps in cand.items()],
            "held_rows": [row("`shipped`: as shipped", held_ref, scale, against=[])]
                         + [row(label[k], eps, scale, against=held_ref) for k, eps in held.items()],
            "reaching": names(k for k, eps in cand.items() if reaching(eps, task)),
            "held_reaching": names(k for k, eps in held.items() if reaching(eps, task)),
            "dominating": names(k for k, eps in cand.items() if dominates(eps, ref)),
            "held_dominating": names(k for k, eps in held.items() if dominates(eps, held_ref)),
            "shipped_reaches": "yes" if reaching(ref, task) else "no"})
    cmd = command(NAME, jobs=jobs, out=out, quick=True if quick else None, **given,
                  tuning_seeds=list(tuning) if tuning != TUNING_SEEDS and not quick else None,
                  heldout_seeds=list(heldout) if heldout != HELDOUT_SEEDS and not quick else None)
    return write_doc(render(TEMPLATES / "every-kick.md.j2", cmd=cmd, now=stamp(results),
                            episodes=episodes, backend=backend or "PyBullet", tuning=tuning, heldout=heldout,
                            tail=TAIL, tuning_rows=tuning_rows, rule_alone=rule_alone,
                            stand_tuning=rows_of("tuning", "stand", pair, tests=True),
                            sections=sections, knobs=knobs, botorch=botorch, bo=BOTORCH,
                            tuning_folders=paths_of("knobs"), heldout_folders=paths_of("knobs-heldout")), doc, out,
                 DOC)


def botorch_section(out: Path, folder: str, backend: str, at: tuple) -> dict:
    """The BoTorch comparison on ``backend``: per learner, the across-episode mean and median of the episodes'
    evaluation mean error at each checkpoint of ``at`` and the mean of their worst cases at the last
    (:func:`~kickctl.comparison.run_curves`), and whether the default's mean and median are at or below BoTorch's
    at every checkpoint."""
    from kickctl.comparison import run_curves
    from kickctl.runs import Run

    curves, worst = {}, {}
    for cell in ("default", "botorch"):
        run = Run.open(Path(out) / folder / cell)
        curves[cell] = {r["trials"]: r for r in run_curves(run)}
        worst[cell] = {r["trials"]: r for r in run_curves(run, "worst_error")}

    def at_t(rows: dict, t: int) -> dict:
        # run_curves ends at the run's last trial: a checkpoint past it is that row (every episode has stopped,
        # each counted with its final model)
        return rows[max(k for k in rows if k <= t)]

    rows = []
    for cell, label in (("default", "the default (GP forward), as shipped"), ("botorch", "BoTorch (qUCB)")):
        c, w = curves[cell], worst[cell]
        rows.append("| " + " | ".join([label, str(at_t(c, at[0])["n"])]
                                      + [f"{at_t(c, t)['mean']:.3g} / {at_t(c, t)['median']:.3g}" for t in at]
                                      + [f"{at_t(w, at[-1])['mean']:.3g}"]) + " |")
    met = {k: all(at_t(curves["default"], t)[k] <= at_t(curves["botorch"], t)[k] for t in at)
           for k in ("mean", "median")}
    return {"backend": backend, "path": str(Path(out) / folder), "at": at, "rows": rows,
            "met": "yes" if met["mean"] and met["median"] else
                   f"no (the mean: {'yes' if met['mean'] else 'no'}; the median: {'yes' if met['median'] else 'no'})"}


def names(cells) -> str:
    """Cell names as the report lists them (```a`, `b```), or "none"."""
    return ", ".join(f"`{c}`" for c in cells) or "none"
