"""Statistics across the episodes of runs, and rank tests between runs: every number a comparison of runs reports.

Per run and metric: mean ± standard error with n, median and interquartile
range over the run's episodes. Between every pair of runs: a two-sided
Mann-Whitney U test on trials to learn and on mean evaluation error (episodes
are independent trainings, so the samples are independent; the test makes no
normality assumption, which trial counts do not meet).

Beside them, the robust statistics of :mod:`kickctl.stats` (rliable's practice): per run
and metric the interquartile mean with a stratified bootstrap 95% interval (``robust``),
and per pair the probability that an episode of one run does better than one of the other,
with its interval (``improvement``); seeded, so the same runs give the same numbers.

The Python API's :func:`kickctl.compare` (:func:`kickctl.api.compare`) is made of this module's pieces.
"""

from __future__ import annotations

import math
from itertools import combinations
from typing import Any, Sequence

import numpy as np

from kickctl.format import DASH, fmt_iqm, fmt_mean, fmt_p, fmt_probability, fmt_value
from kickctl.runs import EPISODE_DONE, Run, evaluation_label

__all__ = ["describe", "episode_metrics", "run_stats", "compare", "format_comparison", "rank_test", "run_curves",
           "trials_to_level", "censored_rank_test", "learning_curve", "stage_stats", "evaluation_stats", "pair_test",
           "robust_stats", "improvement_stats", "ComparisonError", "mismatch", "format_tests", "sweep_trials"]

#: Metrics read from each episode, in display order.
METRICS = ("trials_total", "demonstrations", "mean_error", "median_error", "worst_error", "success_rate")


def describe(values: Sequence[float]) -> dict[str, Any]:
    """mean, standard error (s / sqrt(n), ddof 1), n, median, q25, q75 and IQR of finite values."""
    v = np.array([x for x in values if x is not None and math.isfinite(x)], float)
    n = len(v)
    if n == 0:
        return {"n": 0, "mean": None, "se": None, "median": None, "q25": None, "q75": None, "iqr": None}
    q25, med, q75 = np.percentile(v, [25, 50, 75])
    se = float(v.std(ddof=1) / math.sqrt(n)) if n > 1 else None
    return {"n": n, "mean": float(v.mean()), "se": se, "median": float(med), "q25": float(q25),
            "q75": float(q75), "iqr": float(q75 - q25)}


def episode_metrics(run: Run) -> list[dict[str, Any]]:
    """One dict per episode: status, trial counts (total and per stage) and evaluation results.

    Read from the run's one ``summary.json`` when it is there (a finished run), else from
    each episode's files (a crashed or running run).
    """
    n = run.episodes()
    whole = run.summary()
    from_summary = bool(whole) and len(whole.get("episodes", [])) == n
    rows = []
    for i in range(n):
        if from_summary:
            s = whole["episodes"][i]
            ev = s.get("evaluation") or {}
        else:
            s = run.episode_summary(i) or {"status": "not_started"}
            ev = run.evaluation(i) or {}
        rows.append({
            "episode": i, "status": s.get("status"), "converged": bool(s.get("converged")),
            "trials_total": s.get("trials_total"), "demonstrations": s.get("demonstrations"),
            "trials_by_stage": dict(s.get("trials_by_stage") or {}),
            "mean_error": ev.get("mean_error"), "median_error": ev.get("median_error"),
            "worst_error": ev.get("worst_error"), "success_rate": ev.get("success_rate"),
            "evaluated": bool(ev), "evaluation": evaluation_label(ev) if ev else None,
        })
    return rows


#: Metrics with an IQM interval per run (``robust``), and whether lower is better
ROBUST_METRICS = {"trials_total": True, "mean_error": True, "worst_error": True, "success_rate": False}
#: Metrics with a probability of improvement per pair of runs (as the rank tests)
IMPROVEMENT_METRICS = ("trials_total", "mean_error")


def robust_stats(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """IQM and its stratified bootstrap interval of each of :data:`ROBUST_METRICS` over
    :func:`episode_metrics` rows (one run: one task, so one stratum)."""
    from kickctl.stats import iqm_interval

    return {m: iqm_interval([[r[m] for r in rows]]) for m in ROBUST_METRICS}


def improvement_stats(a: Sequence[dict[str, Any]], b: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Probability that an episode of ``a`` does better than one of ``b`` (fewer trials, lower
    error; ties half), with its interval, on each of :data:`IMPROVEMENT_METRICS`."""
    from kickctl.stats import improvement_interval

    return {m: improvement_interval([r[m] for r in a], [r[m] for r in b], lower_is_better=ROBUST_METRICS[m])
            for m in IMPROVEMENT_METRICS}


def run_stats(run: Run) -> dict[str, Any]:
    """Across-episode statistics of one run."""
    rows = episode_metrics(run)
    info = run.info()
    stages: list[str] = []
    for r in rows:
        for name in r["trials_by_stage"]:
            if name not in stages:
                stages.append(name)
    return {
        "run": str(run.path), "name": run.path.name, "status": run.status(), "task": info.get("task"),
        "backend": info.get("backend"), "regimen": info.get("regimen"),
        "episodes": len(rows), "finished": sum(r["status"] in ("completed", "not_converged") for r in rows),
        "converged": sum(r["converged"] for r in rows), "evaluated": sum(r["evaluated"] for r in rows),
        "evaluations": sorted({r["evaluation"] for r in rows if r["evaluation"]}),
        "metrics": {m: describe([r[m] for r in rows]) for m in METRICS},
        "robust": robust_stats(rows),
        "trials_by_stage": {st: describe([r["trials_by_stage"].get(st) for r in rows]) for st in stages},
        "per_episode": rows,
    }


def rank_test(a: Sequence[float], b: Sequence[float]) -> dict[str, Any]:
    """Two-sided Mann-Whitney U test; ``p`` is None when either sample is empty."""
    from scipy.stats import mannwhitneyu

    a = [x for x in a if x is not None and math.isfinite(x)]
    b = [x for x in b if x is not None and math.isfinite(x)]
    if not a or not b:
        return {"test": "mannwhitneyu", "U": None, "p": None, "n": [len(a), len(b)]}
    res = mannwhitneyu(a, b, alternative="two-sided")
    p = float(res.pvalue)
    return {"test": "mannwhitneyu", "U": float(res.statistic), "p": p if math.isfinite(p) else None,
            "n": [len(a), len(b)]}


class ComparisonError(ValueError):
    """Runs that cannot be compared: another task, or evaluations made another way."""


def mismatch(stats: Sequence[dict[str, Any]]) -> str | None:
    """What makes :func:`run_stats` of several runs incomparable, in one line, or None.

    Runs differ when their tasks differ, or when their evaluations (mode, number of
    conditions, seed; each run's episodes may hold only one way) differ: their errors
    then measure different things.
    """
    tasks = {s["task"] for s in stats}
    if len(tasks) > 1:
        return "the runs are of different tasks: " + "; ".join(f"{s['name']} {s['task']}" for s in stats)
    ways = [tuple(s["evaluations"]) for s in stats if s["evaluations"]]
    if len(set(ways)) > 1 or any(len(w) > 1 for w in ways):
        return ("the runs were evaluated differently (mode, n, seed): "
                + "; ".join(f"{s['name']} {' + '.join(s['evaluations'])}" for s in stats if s["evaluations"]))
    return None


def compare(runs: Sequence[Run], *, allow_mixed: bool = False) -> dict[str, Any]:
    """Statistics of every run and a rank test for every pair of runs.

    Raises
    ------
    ComparisonError
        If the runs differ in task or in how they were evaluated (:func:`mismatch`),
        unless ``allow_mixed``; the result then holds the difference as ``mismatch``.
    """
    stats = [run_stats(r) for r in runs]
    why = mismatch(stats)
    if why is not None and not allow_mixed:
        raise ComparisonError(f"cannot compare: {why}")
    tests = []
    for (i, a), (j, b) in combinations(enumerate(stats), 2):
        tests.append({"a": a["name"], "b": b["name"], **pair_test(a["per_episode"], b["per_episode"]),
                      "improvement": improvement_stats(a["per_episode"], b["per_episode"])})
    return {"runs": stats, "tests": tests, "mismatch": why}


def _fmt(d: dict, digits: int = 3) -> str:
    """mean ± s.e. (n=), median, IQR: the text table's summary of a :func:`describe` result."""
    if not d or d["n"] == 0:
        return DASH
    return f"{fmt_mean(d, digits, n=True)}, median {fmt_value(d['median'], digits)}, IQR {fmt_value(d['iqr'], digits)}"


CONFIDENCE_TEXT = "95%"


def _fmt_iqm(d: dict, digits: int = 3) -> str:
    """The IQM with its interval, and how the interval was made."""
    if not d or d.get("iqm") is None:
        return DASH
    return (fmt_iqm(d, digits) + ("" if d.get("ci") else " (no interval: n < 2)")
            + f" (n={d['n']}, {d['confidence']:.0%} stratified bootstrap)")


def format_tests(result: dict[str, Any]) -> list[str]:
    """The rank tests and probabilities of improvement of :func:`compare`'s result, as text lines
    (none for a single run): what ``compare-runs`` prints for runs and for a sweep's cells alike."""
    if not result["tests"]:
        return []

    lines = ["Mann-Whitney U, two-sided (p):"]
    for t in result["tests"]:
        lines.append(f"  {t['a']} vs {t['b']}: trials to learn p={fmt_p(t['trials_total'], 3)}, "
                     f"mean error p={fmt_p(t['mean_error'], 3)}")
    lines.append(f"probability of improvement, P(an episode of a does better than one of b), "
                 f"{CONFIDENCE_TEXT} stratified bootstrap interval:")
    for t in result["tests"]:
        imp = t.get("improvement", {})
        lines.append(f"  {t['a']} over {t['b']}: fewer trials {fmt_probability(imp.get('trials_total'))}, "
                     f"lower mean error {fmt_probability(imp.get('mean_error'))}")
    return lines


def format_comparison(result: dict[str, Any]) -> str:
    """A plain-text report of :func:`compare`'s result."""
    lines = []
    labels = {"trials_total": "trials to learn", "demonstrations": "demonstrations",
              "mean_error": "eval mean error (m)", "median_error": "eval median error (m)",
              "worst_error": "eval worst error (m)",
              "success_rate": "eval success rate"}
    for s in result["runs"]:
        lines.append(f"{s['name']}  ({s['task']} task, {s['backend']}, {s['status']}; {s['episodes']} episode(s), "
                     f"{s['converged']} converged, {s['evaluated']} evaluated)")
        lines.append(f"  {'evaluation':<22} {' + '.join(s['evaluations']) or 'none'}")
        for m in METRICS:
            lines.append(f"  {labels[m]:<22} {_fmt(s['metrics'][m])}")
        for st, d in s["trials_by_stage"].items():
            lines.append(f"  {'trials, stage ' + st:<22} {_fmt(d)}")
        for m, d in s.get("robust", {}).items():
            lines.append(f"  {'IQM ' + labels[m].replace('eval ', ''):<22} {_fmt_iqm(d)}")
    lines += format_tests(result)
    if "plot" in result:
        lines.append(f"plot {result['plot']}")
    return "\n".join(lines)


# -- sweeps ----------------------------------------------------------------------------

#: The per-cell metrics of a sweep's table, in display order.
SWEEP_METRICS = ("trials_total", "mean_error", "worst_error", "success_rate")


def _short_value(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_short_value(x) for x in v) + "]"
    return str(v)


def sweep_table(path) -> dict[str, Any]:
    """One row per cell of the sweep at ``path``, keyed by its grid values (and regimen).

    Returns ``{"sweep", "status", "keys", "cells": [row]}``: ``keys`` are the
    grid keys, with ``regimen`` first when the sweep crosses several regimens; a
    row has those keys' values, the cell's name, status, episode counts
    (``finished``, ``unfinished``: begun, not ended; ``started``: whether any
    episode logged a trial) and :func:`describe` of each of :data:`SWEEP_METRICS`:
    trials to learn over the finished episodes only (an interrupted episode's count
    so far is not a number of trials to learn).
    """
    from pathlib import Path

    from kickctl.runs import open_sweep

    sw = open_sweep(path)
    rec = sw.record
    keys = [g["key"] for g in rec.get("grid", [])]
    several = len(rec.get("regimens", [])) > 1
    rows = []
    for cell in rec["cells"]:
        run_dir = Path(sw.path) / cell["run"]
        values = {k: cell.get("overrides", {}).get(k) for k in keys}
        row = {"name": cell["name"], "regimen": cell["regimen"], "values": values, "status": cell.get("status"),
               "run": str(run_dir)}
        if (run_dir / "run.json").is_file():
            st = run_stats(Run.open(run_dir))
            eps = st["per_episode"]
            finished = [r for r in eps if r["status"] in EPISODE_DONE]
            begun = [r for r in eps if r not in finished and (r["trials_total"] or 0) > 0]
            metrics = {m: st["metrics"][m] for m in SWEEP_METRICS}
            metrics["trials_total"] = describe([r["trials_total"] for r in finished])
            row.update(episodes=st["episodes"], converged=st["converged"], evaluated=st["evaluated"],
                       finished=len(finished), unfinished=len(begun), started=bool(finished or begun),
                       evaluations=st["evaluations"], task=st["task"], metrics=metrics, robust=st["robust"])
        else:
            row.update(episodes=0, converged=0, evaluated=0, finished=0, unfinished=0, started=False,
                       evaluations=[], task=None, metrics={m: describe([]) for m in SWEEP_METRICS})
        rows.append(row)
    return {"sweep": str(sw.path), "status": sw.status(), "keys": (["regimen"] if several else []) + keys,
            "cells": rows}


def cell_label(row: dict, key: str) -> str:
    """A cell's value of ``key`` as text (``regimen``: the file's stem)."""
    if key == "regimen":
        from pathlib import Path

        return Path(row["regimen"]).stem
    return _short_value(row["values"].get(key))


def sweep_trials(row: dict) -> str:
    """A :func:`sweep_table` row's trials to learn as text: mean ± se over its finished episodes,
    how many are unfinished, or ``not started``."""
    if not row.get("started", True):
        return "not started"
    d = row["metrics"]["trials_total"]
    text = fmt_mean(d, 4, se_digits=2)
    return text + (f" ({row['unfinished']} unfinished)" if row.get("unfinished") else "")


def format_sweep(table: dict[str, Any]) -> str:
    """A plain-text table of :func:`sweep_table`: one line per cell."""
    keys = table["keys"] or ["regimen"]
    head = [k.rsplit(".", 1)[-1] if k != "regimen" else k for k in keys]
    cols = head + ["status", "converged", "trials (mean ± se, finished)", "median", "eval mean (m)",
                   "eval worst (m)", "success"]
    lines = []
    for row in table["cells"]:
        m = row["metrics"]

        trials = sweep_trials(row)
        lines.append([cell_label(row, k) for k in keys] + [
            str(row["status"]), f"{row['converged']}/{row['episodes']}", trials,
            DASH if not m["trials_total"]["n"] else fmt_value(m["trials_total"]["median"], 4), fmt_mean(m["mean_error"], se_digits=2),
            fmt_mean(m["worst_error"], se_digits=2), "-" if not m["success_rate"]["n"] else f"{m['success_rate']['mean']:.0%}"])
    widths = [max(len(c), *(len(r[i]) for r in lines)) if lines else len(c) for i, c in enumerate(cols)]
    fmt = "  ".join("{:<%d}" % w for w in widths)
    ways = sorted({w for row in table["cells"] for w in row.get("evaluations", [])})
    return "\n".join([f"evaluation: {' + '.join(ways) or 'none yet'}", fmt.format(*cols)]
                     + [fmt.format(*r) for r in lines])


# -- learning curves (anytime evaluation) -------------------------------------------------

def run_curves(run: Run, metric: str = "mean_error") -> list[dict[str, Any]]:
    """Across-episode statistics of a run's learning curves (``curve.json``), one row per checkpoint.

    Each row is ``{"trials": t, **describe(metric of every episode at t)}``, in
    ascending t over the checkpoints any episode has; an episode counts at t
    only if its curve has that checkpoint with a value (one that stopped before t
    counts with its final model). The rows end at the run's last trial (the most
    any episode logged): checkpoints past it give one row there
    (:func:`kickctl.evaluation.curve_points`).
    Empty if no episode has a curve.
    """
    from kickctl.evaluation import curve_points

    curves = [c for c in (run.curve(i) for i in range(run.episodes())) if c]
    if not curves:
        return []
    last = max(int(c.get("trials_logged") or max(p["trials"] for p in c["points"])) for c in curves)
    values: dict[int, list[float]] = {}
    for c in curves:
        for p in curve_points(c.get("points", []), last):
            values.setdefault(int(p["trials"]), []).append(p.get(metric))
    return [{"trials": t, **describe(values[t])} for t in sorted(values)]


def trials_to_level(points: Sequence[dict], level: float, metric: str = "mean_error") -> int | None:
    """The first checkpoint of one episode's curve at which ``metric`` is at or below ``level``, else None."""
    for p in sorted(points, key=lambda p: p["trials"]):
        v = p.get(metric)
        if v is not None and v <= level:
            return int(p["trials"])
    return None


def censored_rank_test(a: Sequence[int | None], b: Sequence[int | None], above: float) -> dict[str, Any]:
    """:func:`rank_test` of two samples of trials to a level where None means "not reached by
    ``above`` trials": those tie, ranked above every reached value."""
    return rank_test([above if x is None else x for x in a], [above if x is None else x for x in b])


# -- the evidence behind a run's numbers -----------------------------------------------

#: The per-episode metrics of an evaluation file, in display order.
EVALUATION_METRICS = ("mean_error", "median_error", "worst_error", "success_rate", "n_infeasible")


def learning_curve(rows: Sequence[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    """The fraction of a run's episodes that have learned every stage by trial t, as step points.

    Parameters
    ----------
    rows : sequence of dict
        :func:`episode_metrics` of one run (``converged`` and ``trials_total`` are read).

    Returns
    -------
    t, fraction : ndarray
        Read as a step function continuing to the right (``where="post"``): the
        fraction is ``fraction[k]`` from ``t[k]`` on. It starts at (0, 0), rises by
        1/n at each converged episode's trial count and ends, flat, at the largest
        trial count of any episode (the budget of one that did not converge).
    """
    n = len(rows)
    if n == 0:
        return np.zeros(1), np.zeros(1)
    done = np.sort([r["trials_total"] for r in rows if r["converged"] and r["trials_total"] is not None])
    end = max([r["trials_total"] or 0 for r in rows] + [1])
    t = np.concatenate([[0], done, [end]]).astype(float)
    f = np.concatenate([[0], np.arange(1, len(done) + 1) / n, [len(done) / n]])
    return t, f


def stage_stats(run: Run) -> dict[str, dict[str, Any]]:
    """Per stage, over the episodes that reached it: trials, goals given up and limit cycles.

    Returns ``{stage name: {"trials", "goals_failed", "limit_cycles"}}``, each a
    :func:`describe`, stages in the order the episodes met them. Read from each
    episode's ``summary.json`` (``trials_by_stage`` and ``stages``).
    """
    trials: dict[str, list[float]] = {}
    failed: dict[str, list[float]] = {}
    cycles: dict[str, list[float]] = {}
    for i in range(run.episodes()):
        s = run.episode_summary(i) or {}
        for name, n in (s.get("trials_by_stage") or {}).items():
            trials.setdefault(name, []).append(n)
        for stage in s.get("stages") or []:
            failed.setdefault(stage["name"], []).append(stage.get("goals_failed", 0))
            cycles.setdefault(stage["name"], []).append(stage.get("limit_cycles", 0))
    names = list(dict.fromkeys([*trials, *failed]))
    return {name: {"trials": describe(trials.get(name, [])), "goals_failed": describe(failed.get(name, [])),
                   "limit_cycles": describe(cycles.get(name, []))} for name in names}


def trial_spending(records) -> dict[str, int]:
    """Where one episode's trials went, goal by goal: demonstrations; fresh goals and their first
    attempts (how many succeeded); the further trials at goals that were then reached (a goal-kind
    trial succeeded); the further trials at goals never reached (the goal budget ran out, or the
    episode ended).

    ``records`` are one episode's trial records (:meth:`kickctl.runs.Run.trials`); the four
    parts ``demos + fresh + reached_more + given_up`` add up to ``trials``."""
    goals: dict = {}
    for r in records:
        goals.setdefault((r.stage, r.goal), []).append(r)
    out = {"trials": len(records), "demos": 0, "fresh": 0, "first_ok": 0, "reached_more": 0, "given_up": 0}
    for g in goals.values():
        if g[0].kind == "demo":
            out["demos"] += len(g)
            continue
        out["fresh"] += 1
        out["first_ok"] += bool(g[0].success)
        more = len(g) - 1
        out["reached_more" if any(r.kind == "goal" and r.success for r in g) else "given_up"] += more
    return out


def evaluation_stats(run: Run, file: str = "evaluation.json") -> dict[str, Any]:
    """Across-episode statistics of the evaluations a run's episodes hold in ``episodes/NNN/<file>``.

    ``file`` is ``evaluation.json`` (written by ``kickctl evaluate`` and sweeps) or
    another evaluation of the same form (for instance at fixed goal points).

    Returns
    -------
    dict
        ``file``, ``episodes`` (how many hold one), ``metrics`` (:func:`describe`
        of each of :data:`EVALUATION_METRICS` over those episodes) and ``kicks``
        (every episode's per-kick records, in episode order).
    """
    from kickctl.runs import read_json

    evals = []
    for i in range(run.episodes()):
        path = run.episode_dir(i) / file
        if path.is_file():
            evals.append(read_json(path))
    return {"file": file, "episodes": len(evals),
            "metrics": {m: describe([e.get(m) for e in evals]) for m in EVALUATION_METRICS},
            "kicks": [k for e in evals for k in e.get("conditions", [])]}


def pair_test(a: Sequence[dict[str, Any]], b: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """:func:`rank_test` of two runs' episodes on trials to learn and on mean evaluation error.

    ``a`` and ``b`` are :func:`episode_metrics` rows (a run's ``per_episode``);
    returns ``{"trials_total": test, "mean_error": test}``.
    """
    return {m: rank_test([r[m] for r in a], [r[m] for r in b]) for m in ("trials_total", "mean_error")}
