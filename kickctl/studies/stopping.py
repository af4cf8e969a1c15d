"""The model-based stopping rule against prowess: trials and evaluation error, both tasks (docs/stopping.md).

It writes docs/stopping.md from the runs it makes (a finished study is reused, a stopped one resumed, both
only when the fingerprint of the resolved cells matches: :mod:`kickctl.study`)::

    kickctl study run stopping --jobs 2 --out /work/runs-20 --doc docs/stopping.md

Each task's default regimen (``one-stage-gp.yaml``, ``stand-kick-noisy-gp.yaml``: the stage is learned after
``prowess`` first-attempt successes in a row) is run beside the same regimen with ``stop: {kind:
predicted-error}`` (``*-sure.yaml``: learned when the forward model predicts a success rate of at least
95% over 64 fixed probe conditions), 20 episodes each on the PyBullet backend, root seed 7071. The rule's
settings are its schema defaults; root seed 6061 ran a first version of the rule (the template's History),
7071 chose nothing and is used by no other report.

The calibration curve: the stand rule as it is and calibrated by its own recent kicks
(``stand-kick-noisy-gp-calibrated.yaml``: ``calibrate: {kicks: 8, level: 0.5}``, chosen on root seed 3636
on the analytic backend), each with ``confidence`` at 80, 90, 95 and 98%, 12 episodes a cell on the PyBullet
backend, root seed 5151, which chose nothing; beside them, the rule waiting as long (``min_goals: 8``) with
its spread as it is, the control for what the waiting alone buys. Evaluated success is the share of each evaluation's conditions
kicked within the rule's own bound (``at``; the evaluation's ``success_rate`` is at its own tolerance, 10 cm
on the stand where the rule's is 5 cm). The prose is ``templates/stopping.md.j2``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from kickctl.comparison import describe as describe_values, rank_test
from kickctl.format import fmt_mean, fmt_p
from kickctl.runs import Run
from kickctl.studies import TEMPLATES
from kickctl.study import Cell, ResultTable, Study, run_study
from kickctl.study.common import command, regimen, render, stamp, stderr_log, summary_line, write_doc

NAME = "stopping"
DOC = "stopping.md"
SEED = 7071
EPISODES = 20
#: (task, prowess regimen, the same with the rule, unit, metres -> unit)
TASKS = (("rolling", "one-stage-gp.yaml", "one-stage-gp-sure.yaml", "m", 1.0),
         ("stand", "stand-kick-noisy-gp.yaml", "stand-kick-noisy-gp-sure.yaml", "cm", 100.0))


#: The calibration curve (the report's *Calibration*): the stand task's rule as it is and calibrated by its own
#: recent kicks (``calibrate``), each at these claimed levels (``confidence``), on a root seed that chose nothing;
#: calibrate's settings were chosen on :data:`CALIBRATION_TUNING_SEED` (analytic backend), never used here.
CALIBRATION_SEED = 5151
CALIBRATION_TUNING_SEED = 3636
CALIBRATION_EPISODES = 12
LEVELS = ("0.8", "0.9", "0.95", "0.98")
#: (cell name prefix, the form's name in the report, its regimen, its overrides): the rule as it is; waiting
#: alone, as long as calibrate does at least (8 goals, each at least one kick) but with the model's spread as it
#: is (the control: what the waiting buys without the widening); calibrated
FORMS = (("sure", "as it is", "stand-kick-noisy-gp-sure.yaml", ()),
         ("waiting", "waiting alone", "stand-kick-noisy-gp-sure.yaml", (("stages.0.stop.min_goals", "8"),)),
         ("calibrated", "calibrated", "stand-kick-noisy-gp-calibrated.yaml", ()))
CONFIDENCE = "stages.0.stop.confidence"


def study(prowess: str, sure: str, seed: int, episodes: int) -> Study:
    return Study(cells=(Cell(regimen(prowess)), Cell(regimen(sure))), seed=seed, episodes=episodes)


def calibration_study(seed: int, episodes: int, backend: str | None = None, sets: tuple[str, ...] = ()) -> Study:
    """Each form of the rule (:data:`FORMS`) at each claimed level (:data:`LEVELS`): cells ``FORM-LEVEL``."""
    cells = tuple(Cell(regimen(reg), overrides + ((CONFIDENCE, level),), name=f"{key}-{level}")
                  for key, _, reg, overrides in FORMS for level in LEVELS)
    return Study(cells=cells, seed=seed, episodes=episodes, backend=backend, sets=sets)


def with_stop_outcomes(table: ResultTable) -> ResultTable:
    """The rows with what the rule claimed and what the evaluation found at the rule's own bound, read from
    each episode's files: ``at`` (the rule's bound; for prowess, which has none, the stage's tolerance, the
    bound its streak is judged by), ``claimed`` (the rule's predicted success rate when it stopped; None if it
    never stopped, or for prowess) and ``success_at_rule`` (the share of the evaluation's conditions kicked
    within ``at``; the evaluation's own ``success_rate`` is at its tolerance, which may be looser)."""
    out, tolerances = [], {}
    for row in table.rows():
        run = Run.open(row["run"])
        if row["run"] not in tolerances:   # the resolved regimen's first stage (every default filled in)
            resolved = yaml.safe_load(run.regimen_yaml.read_text(encoding="utf-8"))
            tolerances[row["run"]] = float(resolved["stages"][0]["tolerance"])
        stage = ((run.episode_summary(row["episode"]) or {}).get("stages") or [{}])[0]
        stop = stage.get("stop") or {}
        ev = run.evaluation(row["episode"]) or {}
        at = stop.get("at", tolerances[row["run"]])
        conditions = ev.get("conditions") or []
        row.update(at=at, eval_tolerance=ev.get("tolerance"), claimed=stop.get("predicted_success") if stage.get("status") == "learned" else None,
                   success_at_rule=float(np.mean([c["error"] < at for c in conditions]))
                   if at is not None and conditions else None)
        out.append(row)
    return ResultTable(out, table.cells)


def _mean(values) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def calibration_section(spec: Study, table: ResultTable, path: Path) -> dict:
    """The calibration curve's rows (one per claimed level: each form's predicted rate at its stop, evaluated
    success at the rule's bound, trials) and per form its largest shortfall below the claimed level, its mean
    gap from the predicted rate at the stop to the evaluated success and its mean trials over the levels, from
    rows with :func:`with_stop_outcomes`' columns."""
    by = table.by_cell()
    rows, shortfall, gaps, trials = [], {}, {}, {}
    for level in LEVELS:
        cols = [f"{float(level):.0%}"]
        for key, name, _, _ in FORMS:
            t = by[f"{key}-{level}"]
            got = t.describe("success_at_rule")
            claimed = _mean(t.values("claimed"))
            cols += ["-" if claimed is None else f"{claimed:.1%}",
                     f"{got['mean']:.1%} ± {got['se']:.1%}" if got["n"] > 1 else f"{got['mean']:.1%}",
                     fmt_mean(t.describe("trials_total"), 3, se_digits=2)]
            shortfall[name] = max(shortfall.get(name, -1.0), float(level) - got["mean"])
            if claimed is not None:
                gaps.setdefault(name, []).append(claimed - got["mean"])
            trials.setdefault(name, []).append(t.describe("trials_total")["mean"])
        rows.append("| " + " | ".join(cols) + " |")
    first = by[f"{FORMS[0][0]}-{LEVELS[0]}"]
    ats = {r["at"] for r in first.rows() if r["at"] is not None}
    at = f"{ats.pop() * 100:g} cm" if len(ats) == 1 else "the rule's bound"
    return {"path": str(path), "rows": rows, "at": at, "seed": spec.seed, "episodes": spec.episodes,
            "tuning_seed": CALIBRATION_TUNING_SEED,
            "shortfall": {name: f"{max(v, 0.0):.1%}" for name, v in shortfall.items()},
            "gap": {name: f"{np.mean(v):.1%}" if v else "-" for name, v in ((n, gaps.get(n)) for _, n, _, _ in FORMS)},
            "trials": {name: f"{np.mean(v):.3g}" for name, v in trials.items()},
            "levels": ", ".join(f"{float(v):.0%}" for v in LEVELS)}


def task_section(task: str, spec: Study, path: Path, table, unit: str, scale: float) -> dict:
    """The numbers of one task's rows (the prowess cell, then the rule's), formatted for the template."""
    by = table.by_cell()
    a, b = (by[c.name] for c in spec.sweep_cells())
    rows = []
    for name, t in (("prowess", a), ("predicted-error", b)):
        success, at_rule = t.describe("success_rate"), _mean(t.values("success_at_rule"))
        rows.append(f"| {name} (`{Path(t.rows()[0]['regimen']).name}`) | {sum(bool(v) for v in t.column('converged'))}"
                    f"/{len(t)} | {fmt_mean(t.describe('trials_total'), 3, se_digits=2, median=True)} | "
                    f"{fmt_mean(t.describe('mean_error'), 3, se_digits=2, median=True, scale=scale)} | "
                    f"{fmt_mean(t.describe('worst_error'), 3, se_digits=2, median=True, scale=scale)} | "
                    f"{success['mean']:.0%} | {'-' if at_rule is None else f'{at_rule:.0%}'} |")
    fewer = 1 - b.describe("trials_total")["mean"] / a.describe("trials_total")["mean"]
    return {"title": task.capitalize(), "path": str(path), "unit": unit, "rows": rows,
            "p_trials": fmt_p(rank_test(a.values("trials_total"), b.values("trials_total"))),
            "p_error": fmt_p(rank_test(a.values("mean_error"), b.values("mean_error"))),
            "fewer": f"{fewer:.0%}", "ratio": f"{b.describe('mean_error')['mean'] / a.describe('mean_error')['mean']:.2f}",
            "success": f"{b.describe('success_rate')['mean']:.0%}",
            "success_at_rule": "-" if _mean(b.values("success_at_rule")) is None
            else f"{_mean(b.values('success_at_rule')):.0%}",
            "at": _bound(b, scale, unit), "eval_tolerance": _bound(b, scale, unit, "eval_tolerance")}


def _bound(t: ResultTable, scale: float, unit: str, column: str = "at") -> str:
    """The rows' one bound (the rule's ``at`` or the evaluation's tolerance) in the report's unit."""
    values = {r.get(column) for r in t.rows()} - {None}
    return f"{values.pop() * scale:g} {unit}" if len(values) == 1 else "-"


def calibration_figure(table: ResultTable, path: Path) -> Path:
    """The calibration curve: each form's evaluated success at the rule's bound (mean ± s.e. over the
    episodes) against the claimed level, beside ``y = x``, and its trials, from rows with
    :func:`with_stop_outcomes`' columns."""
    from kickctl.plots import scaling_figure

    by = table.by_cell()
    points = [{"series": name, "x": 100 * float(level),
               "evaluated": describe_values([100 * v for v in by[f"{key}-{level}"].values("success_at_rule")
                                             if v is not None]),
               "trials": by[f"{key}-{level}"].describe("trials_total")}
              for key, name, _, _ in FORMS for level in LEVELS]
    path.parent.mkdir(parents=True, exist_ok=True)
    return scaling_figure(points, path, x_label="claimed success (%): the rule's confidence",
                          metrics={"evaluated": "evaluated success within the rule's bound (%)",
                                   "trials": "trials to stop"}, identity=("evaluated",))


def describe() -> str:
    """One line: what the study measures."""
    return summary_line(__doc__)


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None, seed: int = SEED,
        episodes: int = EPISODES) -> Path:
    """Run or reuse both tasks' studies and the calibration curve's under ``out`` and write the report
    (default ``out/stopping.md``). ``episodes`` scales the calibration study with the others
    (:data:`CALIBRATION_EPISODES` at the default :data:`EPISODES`)."""
    log = log or stderr_log()
    sections, results = [], []
    for task, prowess, sure, unit, scale in TASKS:
        spec = study(prowess, sure, seed, episodes)
        res = run_study(spec, out, f"{task}-stop-{seed}", jobs=jobs, log=log)
        log(f"{task}: {res.how} {res.path}")
        results.append(res)
        sections.append(task_section(task, spec, res.path, with_stop_outcomes(res.table()), unit, scale))
    cal = calibration_study(CALIBRATION_SEED, max(2, round(episodes * CALIBRATION_EPISODES / EPISODES)))
    res = run_study(cal, out, f"stand-calibration-{CALIBRATION_SEED}", jobs=jobs, log=log)
    log(f"calibration: {res.how} {res.path}")
    results.append(res)
    cal_table = with_stop_outcomes(res.table())
    calibration = calibration_section(cal, cal_table, res.path)
    page = Path(doc) if doc is not None else Path(out) / DOC
    figure = calibration_figure(cal_table, page.parent / "img" / "stopping" / "calibration.png")
    calibration["figure"] = str(figure.relative_to(page.parent))
    cmd = command(NAME, jobs=jobs, out=out, seed=seed if seed != SEED else None,
                  episodes=episodes if episodes != EPISODES else None)
    return write_doc(render(TEMPLATES / "stopping.md.j2", cmd=cmd, now=stamp(results), seed=seed, episodes=episodes,
                            tasks=sections, calibration=calibration), doc, out, DOC)
