"""Decompositions found from data and informative goals: one command, one report (docs/decomposition.md).

1. ``kickctl decompose`` on the rolling task (from ``paper-4stage-improved.yaml``) and on the stand task
   with tracker noise (from ``stand-kick-noisy-improved.yaml``), each run ``--repeats`` times as a
   command (probes, analysis, writing, process start-up and PyBullet's load included) to time it; the
   written regimens go to ``OUT/regimens/auto-rolling.yaml`` and ``OUT/regimens/auto-stand.yaml`` (the ones
   shipped in ``regimens/`` are copies of a past report's).
2. Two sweeps (kickctl.sweeps, memory-frozen evaluation of every episode), root seed ``seed``:
   the automatic stages on the rolling task and the hand-made four stages beside them over
   ``episodes_long`` episodes; one stage, the hand-made and automatic stages of both tasks and the
   goal-sampling rows (uniform, spread, informative) over ``episodes`` episodes.
3. docs/decomposition.md: how the analysis works, what it found, the tables, the targets and the
   Mann-Whitney tests (kickctl.comparison).

Usage::

    kickctl study run decomposition --jobs 2 --out runs/decomposition --doc docs/decomposition.md   # 33 min here
    kickctl study run decomposition --out /tmp/dec --option episodes=2 --option episodes_long=2 --option repeats=1

The harder 5-D and 6-D tasks are not on main yet: when they land, add a :class:`Task` row for each to
:data:`TASKS` (its source regimen, its one-stage regimen) and the report gains their rows.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from kickctl.format import fmt_mean, fmt_p
from kickctl.studies import TEMPLATES
from kickctl.study.common import command, kept_measurement, regimen, render, stamp, summary_line, wall_seconds, write_doc

NAME = "decomposition"
DOC = "decomposition.md"

#: The paper's rolling figures (section 4.1) and the issue's targets.
PAPER_ROLLING = {"trials": 346, "mean_error": 0.35, "worst_error": 0.98}
INFORMATIVE_TARGETS = {"rolling": {"worst_error": 0.50, "trials": 200}, "stand": {"worst_error": 0.08, "trials": 25}}
DECOMPOSE_SECONDS = 120.0
#: root seed of the report: used to choose no setting (the tuning runs used 1000)
REPORT_SEED = 7000


@dataclass(frozen=True)
class Task:
    """One task of the report with one learner: the regimen decompose starts from, its hand-made and its
    one-stage regimen."""

    name: str
    source: str          # kickctl decompose's input (its practice settings are kept), a shipped regimen
    auto: str            # the written regimen's file name (in OUT/regimens/)
    hand: str | None     # hand-made stages (None: the task's hand-made regimen is one stage, or not run here)
    one: str             # one stage, as shipped
    task: str = ""       # rolling | stand (the targets'); default: the name
    learner: str = "LWR"

    @property
    def kind(self) -> str:
        return self.task or self.name

    @property
    def shipped_sampling(self) -> str:
        """The goal sampling the task's regimens ship with (rolling: spread, stand: uniform)."""
        return "spread" if self.kind == "rolling" else "uniform"


TASKS = (
    Task("rolling", "paper-4stage-improved.yaml", "auto-rolling.yaml", "paper-4stage-improved.yaml",
         "one-stage-improved.yaml"),
    Task("stand", "stand-kick-noisy-improved.yaml", "auto-stand.yaml", None, "stand-kick-noisy-improved.yaml"),
    # each task's default learner (issue 20, item 5): decompose starts from the default-learner regimens;
    # the hand-made four stages with the default learner are docs/dimension.md's 4d-staged-gp, not rerun here
    Task("rolling-gp", "paper-4stage-gp.yaml", "auto-rolling-gp.yaml", None, "one-stage-gp.yaml", "rolling",
         "GP forward (default)"),
    Task("stand-gp", "stand-kick-noisy-gp.yaml", "auto-stand-gp.yaml", None, "stand-kick-noisy-gp.yaml", "stand",
         "GP forward (default)"),
)
SAMPLING = ("uniform", "spread", "informative")


def _kickctl() -> list[str]:
    exe = Path(sys.executable).parent / "kickctl"
    return [str(exe)] if exe.exists() else [sys.executable, "-c", "from kickctl.cli import main; main()"]


def auto_path(out: Path, task: Task) -> Path:
    """Where the study writes ``task``'s decomposed regimen: ``out/regimens/<task.auto>``."""
    return Path(out) / "regimens" / task.auto


def decompose_once(task: Task, seed: int, out: Path) -> dict:
    """One timed ``kickctl decompose`` writing :func:`auto_path`: its summary, wall time (s) and the 1-minute
    load average before it."""
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.run(_kickctl() + ["decompose", regimen(task.source), "--seed", str(seed), "-o",
                                       str(auto_path(out, task)), "--json"], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        from kickctl.runs import RunError

        raise RunError(f"kickctl decompose {task.source} exited {proc.returncode}: "
                       f"{proc.stderr.strip().splitlines()[-1:] or ''}")
    return {"summary": json.loads(proc.stdout), "wall": wall, "load": load}


def run_decompose(task: Task, seed: int, repeats: int, out: Path) -> dict:
    """``kickctl decompose`` run once, writing :func:`auto_path` (the regimen the study's cells train), and its
    wall time over ``repeats`` runs: the summary of the last and every wall time (s) and load average. The
    timings are kept beside the regimen (:func:`~kickctl.study.common.kept_measurement`) while the regimen
    and what the analysis found are the same, so a report of reused runs is written again byte for byte."""
    import hashlib

    auto = auto_path(out, task)
    auto.parent.mkdir(parents=True, exist_ok=True)
    first = decompose_once(task, seed, out)
    key = {"task": task.name, "seed": seed, "repeats": repeats, "regimen_sha256": hashlib.sha256(auto.read_bytes())
           .hexdigest(), "found": {k: v for k, v in first["summary"].items() if k != "seconds"}}

    def measure() -> dict:
        runs = [first] + [decompose_once(task, seed, out) for _ in range(repeats - 1)]
        return {"summary": runs[-1]["summary"], "walls": [r["wall"] for r in runs], "loads": [r["load"] for r in runs]}

    return kept_measurement(auto.with_name(auto.name + ".timing.json"), key, measure)


def run_cells(cells, episodes: int, seed: int, out: Path, name: str, jobs: int) -> Path:
    """Train and evaluate explicit cells as one study: reused if a finished one of the same resolved
    cells is there (a report regenerated after a prose edit), resumed if it stopped, refused (naming
    what differs) if it was made for other cells."""
    from kickctl.runs import RunError
    from kickctl.study import Study, run_study

    res = run_study(Study(tuple(cells), seed=seed, episodes=episodes), out, name, jobs=jobs)
    if res.status != "completed":
        raise RunError(f"sweep {res.path} ended {res.status}")
    return res.path


def cells_for(long: bool, out: Path):
    """The report's cells: the long rows (automatic against hand-made stages) or the short ones; the
    automatic stages are the regimens written under ``out`` (:func:`auto_path`)."""
    from kickctl.study import Cell

    by = {t.name: t for t in TASKS}
    if long:
        return [Cell(regimen("paper-4stage-improved.yaml"), name="rolling-hand"),
                Cell(str(auto_path(out, by["rolling"])), name="rolling-auto"),
                Cell(str(auto_path(out, by["rolling-gp"])), name="rolling-gp-auto")]
    cells = []
    for t in TASKS:
        for s in SAMPLING:
            cells.append(Cell(regimen(t.one), (("stages.0.goal_sampling", s),), f"{t.name}-one-{s}"))
        if t.hand is not None:
            cells.append(Cell(regimen(t.hand), name=f"{t.name}-hand"))
        for s in SAMPLING:
            cells.append(Cell(str(auto_path(out, t)), (("stages.0.goal_sampling", s),), f"{t.name}-auto-{s}"))
    return cells


# ---------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------

def _stats(sweep: Path) -> dict[str, dict]:
    from kickctl.comparison import run_stats
    from kickctl.runs import Run
    from kickctl.runs import open_sweep

    sw = open_sweep(sweep)
    return {c["name"]: run_stats(Run.open(sw.path / c["run"])) for c in sw.record["cells"]}


def _row(name: str, st: dict, what: str) -> str:
    m = st["metrics"]
    return (f"| `{name}` | {what} | {st['episodes']} | {st['converged']}/{st['episodes']} | "
            f"{fmt_mean(m['trials_total'], 4, se_digits=2)} | {m['trials_total']['median']:.4g} | "
            f"{fmt_mean(m['mean_error'], se_digits=2)} | {fmt_mean(m['worst_error'], se_digits=2)} | "
            f"{m['worst_error']['median']:.3g} | {fmt_mean(m['success_rate'], 2, se_digits=2)} |")


def _values(st: dict, metric: str) -> list[float]:
    return [r[metric] for r in st["per_episode"]]


def _test(a: dict, b: dict, metric: str) -> str:
    from kickctl.comparison import rank_test

    from kickctl.study.markdown import fmt_p

    return fmt_p(rank_test(_values(a, metric), _values(b, metric)))


def diagnostics(cell_dir: Path) -> dict:
    """What the goals and the evaluation kicks of a cell's episodes did: per-episode means of goals drawn,
    their first-attempt success rate, goals given up, infeasible evaluation kicks, and the worst case over the
    feasible evaluation kicks only, with the share of episodes whose worst case is an infeasible kick."""
    from kickctl.comparison import describe
    from kickctl.runs import Run

    run = Run.open(cell_dir)
    goals, first, failed, infeasible, worst_feasible, worst_is_miss = [], [], [], [], [], []
    for i in range(run.episodes()):
        st = (run.episode_summary(i) or {}).get("stages", [])
        g = sum(x.get("goals", 0) for x in st)
        goals.append(g)
        first.append(sum(x.get("first_try_successes", 0) for x in st) / g if g else None)
        failed.append(sum(x.get("goals_failed", 0) for x in st))
        kicks = (run.evaluation(i) or {}).get("conditions", [])
        miss = [k for k in kicks if not k.get("feasible")]
        hit = [k["error"] for k in kicks if k.get("feasible")]
        infeasible.append(len(miss))
        worst_feasible.append(max(hit) if hit else None)
        worst_is_miss.append(float(bool(miss) and max(k["error"] for k in miss) >= max(hit, default=0.0)))
    return {"goals": describe(goals), "first_try": describe(first), "given_up": describe(failed),
            "infeasible": describe(infeasible), "worst_feasible": describe(worst_feasible),
            "worst_is_miss": describe(worst_is_miss)}


def _matrix(rows: list[str], cols: list[str], values, errors) -> list[str]:
    out = ["| | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for r, vals, errs in zip(rows, values, errors):
        out.append(f"| {r} | " + " | ".join(f"{v:.2f} ± {e:.2f}" for v, e in zip(vals, errs)) + " |")
    return out


HEAD = ("| cell | regimen | episodes | converged | trials to learn: mean ± s.e. | median | eval mean error (m) | "
        "eval worst case (m) | worst: median | success rate |\n|---|---|---|---|---|---|---|---|---|---|")



def _method() -> str:
    """The method section (templates/decomposition-method.md.j2) with the settings the code uses."""
    from kickctl import decompose as d
    from kickctl.learning.design import INFORMATIVE_CANDIDATES
    from kickctl.learning.params import LWRParams
    from kickctl.regimen import load_regimen

    n = {t.kind: d.default_probes(load_regimen(regimen(t.source))) for t in TASKS}
    return render(TEMPLATES / "decomposition-method.md.j2", per_dim=d.PROBES_PER_DIMENSION, per_dim_rolling=n["rolling"],
                  per_dim_stand=n["stand"], scale=f"{100 * d.PROBE_SCALE:g}", max_k=LWRParams().max_neighbors,
                  queries=d.SPAN_QUERIES, halves=d.HALVES, candidates=INFORMATIVE_CANDIDATES)


def report_text(dec: dict, short: Path, long: Path, args) -> str:
    """docs/decomposition.md's text; ``args``: the run's options (``jobs``, ``seed``, ``episodes``,
    ``episodes_long``, ``out``, ``cmd``)."""
    from kickctl.decompose import stage_line
    from kickctl.regimen import load_regimen

    S, L = _stats(short), _stats(long)
    lines = ["# Decompositions found from data, and informative goals", "",
             f"Generated by `{args.cmd}` (runs finished {stamp([short, long])}; "
             f"PyBullet backend; 2 cores shared with other agents' work, so wall times are noisy). Wall time of the "
             f"sweeps, training and evaluation (from their sweep.json): {wall_seconds(long) / 60:.1f} min "
             f"({args.episodes_long}-episode rows) and {wall_seconds(short) / 60:.1f} min ({args.episodes}-episode rows). "
             f"Every number below comes from that run: sweeps `{short}` and `{long}` "
             "(inspect with `kickctl compare-runs`). Root seed of every probe and episode: "
             f"{args.seed}, used to choose no setting; the settings (the decomposition rule's thresholds, the probe "
             "count and scale, the informative rule and its candidate count) were chosen on root seed 1000.", "",
             _method()]
    lines += ["## What the analysis found", ""]
    for t in TASKS:
        d = dec[t.name]
        s = d["summary"]
        reg = load_regimen(auto_path(args.out, t))
        lines += [f"### {t.kind} task, {t.learner} (`kickctl decompose regimens/{t.source} --seed {args.seed} -o "
                  f"OUT/regimens/{t.auto}`)", "",
                  f"{s['demonstrations']} demonstrations and {s['probes']} probes ({s['feasible']} feasible); "
                  f"tolerance unit {s['tolerance']:g} m (the source's last stage). Span of h the task needs "
                  "(fraction of each range): " + ", ".join(f"{n} {v:.2f}" for n, v in zip(s["h"], s["h_span"])) + ".",
                  "", "Coupling M (tolerances moved over the span the task needs; ± standard error):", ""]
        lines += _matrix(s["outcomes"], s["h"], s["coupling"], s["coupling_se"])
        if s["x0"]:
            lines += ["", "x0 coupling X (tolerances moved over the x0 range, h held):", ""]
            lines += _matrix(s["outcomes"], s["x0"], s["x0_coupling"], s["x0_coupling_se"])
        lines += ["", "Singular values of M: " + ", ".join(f"{v:.2f}" for v in s["singular_values"]) + ".", ""]
        for i, st in enumerate(s["stages"]):
            lines.append(f"* stage {i + 1} `{reg.stages[i].name}`: {stage_line(st)}")
        if s["dropped_h"]:
            lines.append(f"* corrected by no stage: {', '.join(s['dropped_h'])}")
        if len(s["stages"]) == 1:
            lines += ["", "**One stage**: an h component that moves one goal component also moves the other by "
                      "half a tolerance or more (not shown to be less), so any split could leave a coupling error of "
                      "half a tolerance or more to a stage that cannot see it. On our scene the data say what "
                      "docs/results.md found by hand: fewer, wider stages."]
        walls = d["walls"]
        lines += ["", f"`kickctl decompose` wall time: median {statistics.median(walls):.1f} s over {len(walls)} "
                  f"runs ({', '.join(f'{w:.1f}' for w in walls)} s; probes {s['seconds']['probes']:.1f} s, "
                  f"analysis {s['seconds']['analysis']:.1f} s of the last); 1-minute load average before each run "
                  f"{', '.join(f'{x:.1f}' for x in d['loads'])} on 2 cores.", ""]

    lines += ["## Rows", "",
              "Trials to learn count every executed trial, demonstrations and probes included (an episode that "
              "does not converge counts its whole budget). Evaluation: each regimen's own (rolling: 50 random "
              "conditions, success within 0.4 m; stand: 30 random targets, success within 0.1 m; seed 12345), "
              "memory frozen; an infeasible kick scores the distance to the farthest goal corner. Mean ± standard "
              "error over episodes.", "", f"### The automatic stages against the hand-made four ({args.episodes_long} "
              "episodes)", "", HEAD]
    lines.append(_row("rolling-hand", L["rolling-hand"], "`paper-4stage-improved` (hand-made four stages)"))
    lines.append(_row("rolling-auto", L["rolling-auto"], "`auto-rolling` (automatic)"))
    lines.append(_row("rolling-gp-auto", L["rolling-gp-auto"], "`auto-rolling-gp` (automatic, from the default "
                                                               "learner's four stages)"))
    lines += ["", f"### One stage, hand-made and automatic stages, goal sampling ({args.episodes} episodes each)", "",
              HEAD]
    for t in TASKS:
        for s in SAMPLING:
            lines.append(_row(f"{t.name}-one-{s}", S[f"{t.name}-one-{s}"], f"`{Path(t.one).stem}`, goals {s}"))
        if t.hand is not None:
            lines.append(_row(f"{t.name}-hand", S[f"{t.name}-hand"], f"`{Path(t.hand).stem}` (hand-made stages)"))
        for s in SAMPLING:
            lines.append(_row(f"{t.name}-auto-{s}", S[f"{t.name}-auto-{s}"], f"`{Path(t.auto).stem}`, goals {s}"))
    lines += ["", "The stand task has no hand-made staged regimen: its hand-made regimen is one stage "
              "(`stand-kick-noisy-improved`, shipped with uniform goals). The written regimens keep their source's "
              "goal sampling (`auto-rolling`: spread, as `paper-4stage-improved`; `auto-stand`: uniform)."]

    def met(v, bound):
        return "met" if v is not None and v <= bound else "**not met**"

    la, lh = L["rolling-auto"]["metrics"], L["rolling-hand"]["metrics"]
    lines += ["", "## Targets", "", "| target | bound | measured | |", "|---|---|---|---|"]
    for cell, who in (("rolling-auto", "LWR"), ("rolling-gp-auto", "default learner")):
        for key, label in (("trials", "trials_total"), ("mean_error", "mean_error"), ("worst_error", "worst_error")):
            v = L[cell]["metrics"][label]["mean"]
            lines.append(f"| automatic stages, rolling, {who}, {label.replace('_', ' ')} ({L[cell]['episodes']} "
                         f"episodes) | <= {PAPER_ROLLING[key]:g} | {v:.3g} | {met(v, PAPER_ROLLING[key])} |")
    for label in ("trials_total", "mean_error", "worst_error"):
        a, h = la[label]["mean"], lh[label]["mean"]
        p = _test(L["rolling-auto"], L["rolling-hand"], label)
        lines.append(f"| automatic better than `paper-4stage-improved`: {label.replace('_', ' ')} | < {h:.3g} | "
                     f"{a:.3g} (Mann-Whitney p = {p}) | {'met' if a < h else '**not met**'} |")
    for t in TASKS:
        tg = INFORMATIVE_TARGETS[t.kind]
        m = S[f"{t.name}-one-informative"]["metrics"]
        w, n = m["worst_error"]["mean"], m["trials_total"]["mean"]
        lines.append(f"| informative goals, {t.kind} one stage, {t.learner}: mean worst case | <= "
                     f"{tg['worst_error']:g} m | {w:.3g} m | {met(w, tg['worst_error'])} |")
        lines.append(f"| informative goals, {t.kind} one stage, {t.learner}: trials | <= {tg['trials']:g} | {n:.4g} | "
                     f"{met(n, tg['trials'])} |")
    for t in TASKS:
        w = statistics.median(dec[t.name]["walls"])
        lines.append(f"| `kickctl decompose` {t.kind} from the {t.learner} regimen, probes included (median wall) | "
                     f"< {DECOMPOSE_SECONDS:g} s | {w:.1f} s | {met(w, DECOMPOSE_SECONDS)} |")

    lines += ["", "## What the goals and the evaluation kicks did", "",
              "Per episode (mean ± s.e. over episodes): fresh goals drawn, the share of them hit at the first "
              "attempt, goals given up at their budget, infeasible evaluation kicks (a miss scores the distance to "
              "the farthest goal corner), the worst case over the feasible evaluation kicks alone, and the share of "
              "episodes whose worst case is a miss.", "",
              "| cell | goals | first-attempt hits | given up | infeasible eval kicks | worst case, feasible kicks (m) "
              "| worst case is a miss |", "|---|---|---|---|---|---|---|"]
    diag = {}
    for name in [c.name for c in cells_for(False, args.out)]:
        d = diag[name] = diagnostics(short / name)
        lines.append(f"| `{name}` | {fmt_mean(d['goals'], se_digits=2)} | {fmt_mean(d['first_try'], 2, se_digits=2)} | {fmt_mean(d['given_up'], 2, se_digits=2)} | "
                     f"{fmt_mean(d['infeasible'], 2, se_digits=2)} | {fmt_mean(d['worst_feasible'], se_digits=2)} | {fmt_mean(d['worst_is_miss'], 2, se_digits=2)} |")
    lines += ["", "### Reading", ""]
    for t in TASKS:
        uni, spr, inf = (S[f"{t.name}-one-{s}"]["metrics"] for s in SAMPLING)
        du, ds, di = (diag[f"{t.name}-one-{s}"] for s in SAMPLING)
        tg = INFORMATIVE_TARGETS[t.kind]
        ok = inf["worst_error"]["mean"] <= tg["worst_error"] and inf["trials_total"]["mean"] <= tg["trials"]
        lines.append(
            f"* {t.kind}, one stage, {t.learner}: informative goals are harder than uniform ones ({di['first_try']['mean']:.0%} hit "
            f"at the first attempt; uniform {du['first_try']['mean']:.0%}, spread {ds['first_try']['mean']:.0%}), and "
            f"the episodes took {inf['trials_total']['mean']:.4g} trials (uniform {uni['trials_total']['mean']:.4g}, "
            f"spread {spr['trials_total']['mean']:.4g}). Their mean worst case is {inf['worst_error']['mean']:.3g} m "
            f"(uniform {uni['worst_error']['mean']:.3g}, spread {spr['worst_error']['mean']:.3g}), its median "
            f"{inf['worst_error']['median']:.3g} m (uniform {uni['worst_error']['median']:.3g}, spread "
            f"{spr['worst_error']['median']:.3g})"
            + (": the mean is pulled up by a few episodes" if inf["worst_error"]["mean"] > 1.5 * inf["worst_error"]["median"]
               else "") + "; over the feasible kicks "
            f"alone it is {di['worst_feasible']['mean']:.3g} m, and in {di['worst_is_miss']['mean']:.0%} of the "
            f"episodes the worst kick is a miss. Mann-Whitney p on the worst case against uniform "
            f"{_test(S[f'{t.name}-one-informative'], S[f'{t.name}-one-uniform'], 'worst_error')}, against spread "
            f"{_test(S[f'{t.name}-one-informative'], S[f'{t.name}-one-spread'], 'worst_error')}. The target "
            f"({tg['worst_error']:g} m at <= {tg['trials']:g} trials) is {'met' if ok else '**not met**'}"
            + ("." if ok else ": on this scene, choosing the goal the memory knows least made the goals harder "
               "without making the worst kick of an episode better."))
    for name, one, source in (("rolling", "one-stage-improved", "paper-4stage-improved"),
                              ("rolling-gp", "one-stage-gp", "paper-4stage-gp")):
        a, o = S[f"{name}-auto-spread"]["metrics"], S[f"{name}-one-spread"]["metrics"]
        stages = len(load_regimen(auto_path(args.out, next(t for t in TASKS if t.name == name))).stages)
        lines.append(
            f"* {name}, automatic against one stage (both spread goals): {a['trials_total']['mean']:.4g} against "
            f"{o['trials_total']['mean']:.4g} trials (p = {_test(S[f'{name}-auto-spread'], S[f'{name}-one-spread'], 'trials_total')}), "
            f"mean error {a['mean_error']['mean']:.3g} against {o['mean_error']['mean']:.3g} m "
            f"(p = {_test(S[f'{name}-auto-spread'], S[f'{name}-one-spread'], 'mean_error')})."
            + (f" The automatic regimen is one stage like `{one}`, but with the probes in its memory from the start and "
               f"the source's practice settings (`{source}`'s last stage: prowess 5, where `{one}` shows prowess 10), "
               "and it corrects only the h components whose effect the probes showed." if stages == 1 else
               f" The automatic regimen has {stages} stages."))
    lines += ["", "## Rank tests (Mann-Whitney U, two-sided; kickctl.comparison.rank_test)", "",
              "| a | b | p trials | p mean error | p worst case |", "|---|---|---|---|---|"]
    pairs = [(L, "rolling-auto", L, "rolling-hand")]
    for t in TASKS:
        ship = t.shipped_sampling
        pairs += [(S, f"{t.name}-one-informative", S, f"{t.name}-one-uniform"),
                  (S, f"{t.name}-one-informative", S, f"{t.name}-one-spread"),
                  (S, f"{t.name}-auto-informative", S, f"{t.name}-auto-{ship}"),
                  (S, f"{t.name}-auto-{ship}", S, f"{t.name}-one-{ship}")]
    # the default learner against LWR, row by row (the same seeds)
    for lwr, gp in (("rolling", "rolling-gp"), ("stand", "stand-gp")):
        for kind in ("one", "auto"):
            for s in SAMPLING:
                pairs.append((S, f"{gp}-{kind}-{s}", S, f"{lwr}-{kind}-{s}"))
    pairs.append((L, "rolling-gp-auto", L, "rolling-auto"))
    for A, a, B, b in pairs:
        lines.append(f"| `{a}` | `{b}` | {_test(A[a], B[b], 'trials_total')} | {_test(A[a], B[b], 'mean_error')} | "
                     f"{_test(A[a], B[b], 'worst_error')} |")
    lines += ["", "## Harder tasks", "", "The 5-D and 6-D tasks are measured in docs/dimension.md (one stage against "
              "hand-made stages, with LWR and with the default learner); their decompositions are not run here. A "
              "`Task` row for each in `TASKS` of `kickctl/studies/decomposition.py` (its source regimen, where its written "
              "regimen goes, its one-stage regimen) would add its decomposition and its rows.", ""]
    return "\n".join(lines) + "\n"


def describe() -> str:
    """One line: what the study measures."""
    return summary_line(__doc__)


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None, seed: int = REPORT_SEED,
        episodes: int = 20, episodes_long: int = 100, repeats: int = 3) -> Path:
    """Decompose every task ``repeats`` times (timed), run or reuse the two sweeps under ``out`` and write
    the report (default ``out/decomposition.md``). The decomposition timings are kept with the regimens they
    timed, so two reports of the same runs are the same bytes."""
    out = Path(out)
    cmd = command(NAME, jobs=jobs, out=out, seed=seed if seed != REPORT_SEED else None,
                  episodes=episodes if episodes != 20 else None,
                  episodes_long=episodes_long if episodes_long != 100 else None,
                  repeats=repeats if repeats != 3 else None)
    args = argparse.Namespace(jobs=jobs, seed=seed, episodes=episodes, episodes_long=episodes_long, out=out, cmd=cmd)
    dec = {t.name: run_decompose(t, seed, repeats, out) for t in TASKS}
    long = run_cells(cells_for(True, out), episodes_long, seed, out, "long", jobs)
    short = run_cells(cells_for(False, out), episodes, seed, out, "short", jobs)
    return write_doc(report_text(dec, short, long, args), doc, out, DOC)
