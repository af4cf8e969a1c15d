"""Reproduce the paper's results on our simulator: one command, one report.

The report's runs are a few sweeps of :mod:`kickctl.sweeps` (one cell per row of
the report: a regimen file and the row's overrides as grid values), trained and
evaluated through one executor (``jobs``):

* root seed 0, the seed the improved regimens were tuned on: ``rolling`` (the
  as-specified four stages and the two improved rolling regimens,
  ``episodes_rolling``), ``ablation`` (the ablations and the ladder rows that add
  one change at a time, ``episodes_ablation``), ``stand`` (``episodes_stand``);
* a held-out root seed (``heldout_seed``), never used to choose a setting:
  ``heldout-rolling`` and ``heldout-stand``, the improved regimens and the
  as-specified ones they are compared with, at the same episode counts. The
  targets and the claims about the improved regimens are judged on these.

Each sweep is an ordinary sweep folder under ``OUT`` (``kickctl compare-runs
OUT/NAME``, ``kickctl sweep --resume OUT/NAME``), run by :func:`kickctl.study.run_study`:
a finished sweep of the same resolved cells (the fingerprint in its ``sweep.json``)
is reused (a report regenerated after a prose edit), a crashed or interrupted one
is resumed, anything else is refused, naming what differs. The wall times the report
gives are the ones the sweeps and their runs recorded. The stand rows are also evaluated at the paper's five points
(``evaluation-paper.json`` beside each episode's ``evaluation.json``). The
statistics come from :mod:`kickctl.comparison`, the figures from :mod:`kickctl.plots`;
this study fills in its prose, ``templates/paper.md.j2``, to make
``docs/results.md`` (figures in ``img/results/`` beside it) and prints, in the report, the ``kickctl sweep``
command lines that re-run any row by hand.

Usage::

    kickctl study run paper --jobs 2 --out runs/paper-final --doc docs/results.md   # the full report (PyBullet)
    kickctl study run paper --out /tmp/paper --option quick=true   # smoke run on the analytic backend

The study is a package, each module one thing, every public name served here: :mod:`.cells` (the
rows, their sweeps, what is gathered from each run), :mod:`.tables` (the report's tables and prose
lines from the gathered rows), :mod:`.measures` (what is measured at report time: sensitivity,
profile) and :mod:`.report` (figures, captions, the template filled in); this module holds the
study's interface (``NAME``, ``DOC``, :func:`describe`, :func:`arguments`, :func:`run`).
"""

from __future__ import annotations

import argparse
import inspect
from pathlib import Path

from kickctl.api import UsageError
from kickctl.studies.paper.cells import (DEFAULT_TARGETS, HELDOUT, PAPER, POINTS_FILE, QUICK_SETS,
                                         REPORT_HELDOUT_SEED, STAGED_GP_BUDGET, STAND_CORNER_MARGIN, STRETCH,
                                         TUNING_SEED, VARIANTS, SweepPlan, Variant, gather, plan_cells, plan_study,
                                         points_evaluation, run_plan, stand_paper_points, sweep_commands, sweep_plans,
                                         sweep_sets, timing)
from kickctl.studies.paper.tables import (DEFAULT_AGAINST, HELDOUT_PAIRS, TUNED_PAIRS, claims_lines, default_lines,
                                          kick_bins, main_table, seed_lines, spending_lines, stage_evidence,
                                          stand_paper_lines, sweep_lines, target_lines, tests_lines)
from kickctl.studies.paper.measures import profile_lines, sensitivity
from kickctl.studies.paper.report import CAPTIONS, figures_of, write_report
from kickctl.study.common import command, kept_measurement, regimen, stamp, stderr_log, summary_line, write_doc

__all__ = ["NAME", "DOC", "describe", "QUICK", "arguments", "run", "PAPER", "STRETCH", "DEFAULT_TARGETS",
           "TUNING_SEED", "STAGED_GP_BUDGET", "REPORT_HELDOUT_SEED", "QUICK_SETS", "Variant", "VARIANTS", "HELDOUT",
           "SweepPlan", "sweep_plans", "sweep_sets", "plan_cells", "plan_study", "timing", "run_plan",
           "STAND_CORNER_MARGIN", "POINTS_FILE", "stand_paper_points", "points_evaluation", "sweep_commands",
           "gather", "main_table", "target_lines", "stand_paper_lines", "TUNED_PAIRS", "HELDOUT_PAIRS", "tests_lines",
           "seed_lines", "claims_lines", "DEFAULT_AGAINST", "default_lines", "spending_lines", "stage_evidence",
           "sweep_lines", "kick_bins", "sensitivity", "profile_lines", "figures_of", "CAPTIONS", "write_report"]

NAME = "paper"
DOC = "results.md"


def describe() -> str:
    """One line: what the study measures."""
    return summary_line(__doc__)


#: ``quick``: the smoke run's sizes (analytic backend unless one is given, 2 episodes a regimen).
QUICK = {"episodes_rolling": 2, "episodes_ablation": 2, "episodes_stand": 2, "episodes_heldout": 2}


def arguments(out: Path, *, jobs: int = 2, **options) -> argparse.Namespace:
    """The options of a run of the report, as the functions of this module read them: ``options`` (the
    keyword arguments of :func:`run`) over their defaults, ``quick`` applied, and ``cmd``, the ``kickctl
    study run`` command that makes the same report. Unknown options or rows: UsageError."""
    defaults = {k: p.default for k, p in inspect.signature(run).parameters.items()
                if p.kind is inspect.Parameter.KEYWORD_ONLY and k not in ("jobs", "doc", "log")}
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise UsageError(f"paper: no option {', '.join(unknown)} (expected some of {', '.join(defaults)})")
    args = argparse.Namespace(**{**defaults, **options}, jobs=jobs, out=Path(out))
    args.only = list(args.only) if args.only else None
    args.cmd = command(NAME, jobs=jobs, out=out, **{k: v for k, v in vars(args).items()
                                                     if k in defaults and v != defaults[k]})
    unknown = sorted(set(args.only or ()) - {v.key for v in VARIANTS})
    if unknown:
        raise UsageError(f"only: no such variant {', '.join(unknown)} (expected some of "
                         f"{', '.join(v.key for v in VARIANTS)})")
    if args.quick:
        args.backend = args.backend or "analytic"
        for key, n in QUICK.items():
            setattr(args, key, min(getattr(args, key), n))
    return args


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None, episodes_rolling: int = 100,
        episodes_ablation: int = 10, episodes_heldout: int = 20, episodes_stand: int = 20,
        heldout_seed: int = REPORT_HELDOUT_SEED, backend: str | None = None, only: list[str] | None = None,
        quick: bool = False) -> Path:
    """Run or reuse the report's sweeps under ``out`` and write the report (default ``out/results.md``, its
    figures in ``img/results/`` beside it). ``only``: just these rows (:data:`VARIANTS` keys); ``quick``: the
    smoke run (:data:`QUICK`, :data:`QUICK_SETS`, the analytic backend unless ``backend`` says)."""
    args = arguments(out, jobs=jobs, episodes_rolling=episodes_rolling, episodes_ablation=episodes_ablation,
                     episodes_heldout=episodes_heldout, episodes_stand=episodes_stand, heldout_seed=heldout_seed,
                     backend=backend, only=only, quick=quick)
    doc = Path(doc) if doc is not None else Path(out) / DOC
    img = doc.parent / "img" / "results"
    args.out.mkdir(parents=True, exist_ok=True)
    img.mkdir(parents=True, exist_ok=True)
    log = log or stderr_log()

    plans = sweep_plans(args)
    sweeps, tuned, heldout = {}, [], []
    for plan in plans:
        log(f"sweep {plan.name}: {len(plan.rows)} cell(s) x {plan.episodes} episode(s), seed {plan.seed}")
        sweeps[plan.name] = s = run_plan(plan, args, log)
        log(f"sweep {plan.name}: {s['how']}")
        (heldout if plan.heldout else tuned).extend(gather(v, plan, s["sweep"]) for v in plan.rows)
    order = {v.key: i for i, v in enumerate(VARIANTS)}
    tuned.sort(key=lambda r: order[r["variant"].key])
    heldout.sort(key=lambda r: order[r["variant"].key])
    figures = figures_of(tuned, heldout, img)
    roll = any(r["variant"].task == "rolling" for r in tuned + heldout)
    sens = sensitivity(args.backend) if roll else []
    try:
        prof = _profile(args) if roll else []
    except Exception as e:  # a profile is never worth losing the report over
        prof = [f"(profile failed: {type(e).__name__}: {e})"]
    sens = sens + ([""] + ["### Where a trial's time goes", ""] + prof if prof else [])
    started = stamp(s["sweep"] for s in sweeps.values())
    return write_doc(write_report(tuned, heldout, plans, sweeps, args, figures, started, doc, sens), doc, out, DOC)


def _profile(args) -> list[str]:
    """:func:`profile_lines` of the as-specified episode, kept in ``OUT/profile.json``
    (:func:`~kickctl.study.common.kept_measurement`): profiled again only when the regimen it trains, as
    resolved, its length or the backend changed."""
    from kickctl.regimen import load_regimen
    from kickctl.sweeps import fingerprint_of

    trials = 60 if args.quick else 400
    reg = load_regimen(regimen("paper-4stage.yaml"), [f"budget={trials}"])
    key = {"trials": trials, "fingerprint": fingerprint_of(["profile"], [reg.model_dump(mode="json")], seed=reg.seed,
                                                           episodes=1, backend=args.backend)["hash"]}
    return kept_measurement(Path(args.out) / "profile.json", key,
                            lambda: {"lines": profile_lines(args.backend, trials)})["lines"]
