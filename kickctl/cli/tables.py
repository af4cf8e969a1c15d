"""What the commands print on stdout: their tables, and their results as JSON (``--json``).

Each function takes what a command computed and prints it; none computes, checks or writes files.
"""

from __future__ import annotations

import json
from pathlib import Path

from kickctl.cli.common import _out
from kickctl.io import jsonable
from kickctl.runs import Run


# ---------------------------------------------------------------------------
# train
# ---------------------------------------------------------------------------

def _print_train_result(run: Run, status: str, summaries: dict[int, dict], figs: list[Path]) -> None:
    n = len(summaries)
    conv = sum(1 for s in summaries.values() if s.get("converged"))
    trials = [s.get("trials_total") for s in summaries.values() if s.get("trials_total") is not None]
    _out(f"run      {run.path}")
    _out(f"status   {status}: {n} episode(s), {conv} converged"
         + (f", trials {min(trials)}-{max(trials)}" if len(set(trials)) > 1 else f", {trials[0]} trials each" if len(trials) > 1 else (f", {trials[0]} trials" if trials else "")))
    for s in summaries.values():
        if s.get("error"):
            _out(f"episode {s.get('episode', '?'):03d} failed: {s['error']}")
    for f in figs:
        _out(f"figure   {f}")
    if status == "interrupted":
        _out(f"resume   kickctl train --resume {run.path}")


def _print_dry_run(rows: list[dict], json_out: bool) -> bool:
    """``train --dry-run``: each demonstration trajectory against the safety envelope; True if all pass."""
    ok = all(r["ok"] for r in rows)
    if json_out:
        _out(json.dumps({"ok": ok, "trajectories": rows}, indent=2))
    else:
        _out(f"{'ep':>3} {'stage':<12} {'ok':<4} {'reason':<30} h")
        for r in rows:
            _out(f"{r['episode']:>3} {r['stage_name']:<12} {'yes' if r['ok'] else 'NO':<4} "
                 f"{(r['reason'] or ''):<30} {' '.join(f'{v:.4g}' for v in r['h'])}")
        _out(f"{sum(r['ok'] for r in rows)}/{len(rows)} demonstration trajectories pass; nothing was moved")
    return ok


# ---------------------------------------------------------------------------
# sweep
# ---------------------------------------------------------------------------

def _print_sweep_plan(rows: list[dict], episodes: int, root_seed: int, json_out: bool) -> None:
    """``sweep --dry-run``: the cells, their overrides and their planned trials."""
    total = sum(r["planned_trials"] for r in rows)
    if json_out:
        _out(json.dumps({"dry_run": True, "seed": root_seed, "episodes": episodes, "cells": rows,
                         "planned_trials": total}, indent=2))
        return
    width = max(len(r["cell"]) for r in rows)
    _out(f"{len(rows)} cell(s) x {episodes} episode(s), seed {root_seed}; nothing was written or trained")
    _out(f"{'cell':<{width}} {'backend':<9} {'budget':>7} {'trials':>9}  overrides")
    for r in rows:
        _out(f"{r['cell']:<{width}} {r['backend']:<9} {r['budget']:>7} {r['planned_trials']:>9}  "
             + (" ".join(r["overrides"]) or "-"))
    _out(f"planned: at most {total} trials ({episodes} episode(s) per cell, each within its regimen's budget)")


def _print_sweep(result, json_out: bool) -> None:
    from kickctl.comparison import sweep_table

    table = sweep_table(result.sweep.path)
    if json_out:
        _out(json.dumps(jsonable({"sweep": str(result.sweep.path), "status": result.status,
                                  "record": result.sweep.record, "cells": table["cells"]}), indent=2))
        return
    _out(f"sweep    {result.sweep.path}")
    # episodes evaluated in all, as on disk (a resumed sweep evaluates only what was left: maybe nothing)
    on_disk = sum(1 for c in result.sweep.record["cells"]
                  for _ in (result.sweep.path / c["run"] / "episodes").glob("*/evaluation.json"))
    _out(f"status   {result.status}: {len(table['cells'])} cell(s), {on_disk} episode(s) evaluated"
         + (f" ({result.evaluated} by this call)" if result.evaluated != on_disk else ""))
    from kickctl.comparison import format_sweep

    _out(format_sweep(table))
    if result.status == "interrupted":
        _out(f"resume   kickctl sweep --resume {result.sweep.path}")


# ---------------------------------------------------------------------------
# evaluate
# ---------------------------------------------------------------------------

def _print_evaluations(run: Run, results: dict[int, dict], figs: list, json_out: bool) -> None:
    """``evaluate``: each episode's evaluation of its final model, and the file it went to."""
    from kickctl.runs import EVALUATION_JSON, evaluation_label

    keys = ("n", "mean_error", "median_error", "worst_error", "success_rate", "n_infeasible", "n_unreachable",
            "tolerance", "mode", "seed")
    if json_out:
        _out(json.dumps({"run": str(run.path), "episodes": [
            {"episode": i, **{k: r.get(k) for k in keys},
             "evaluation": str(run.episode_dir(i) / r["file"])} for i, r in sorted(results.items())],
            "figures": [str(f) for f in figs]}, indent=2))
    else:
        first = next(iter(results.values()))
        _out(f"run {run.path}: {len(results)} episode(s) evaluated "
             f"({evaluation_label(first)}, tolerance {first['tolerance']:g} m)")
        if first["file"] != EVALUATION_JSON:
            _out(f"written to episodes/NNN/{first['file']}, beside the regimen's own {EVALUATION_JSON} "
                 "(which is kept, and is what compare-runs and report read)")
        _out(f"{'episode':>7} {'n':>4} {'mean':>8} {'median':>8} {'worst':>8} {'success':>8} {'infeasible':>10} "
             f"{'unreachable':>11}")
        for i, r in sorted(results.items()):
            _out(f"{i:>7} {r['n']:>4} {r['mean_error']:>8.4f} {r['median_error']:>8.4f} {r['worst_error']:>8.4f} "
                 f"{r['success_rate']:>8.1%} {r['n_infeasible']:>10} {r.get('n_unreachable', 0):>11}")
        for f in figs:
            _out(f"figure {f}")


def _print_curves(run: Run, at: list[int], curves: dict[int, dict], json_out: bool) -> None:
    """``evaluate --at``: each episode's learning curve."""
    if json_out:
        _out(json.dumps({"run": str(run.path), "at": at, "episodes": [
            {"episode": i, "points": c["points"], "curve": str(run.episode_dir(i) / "curve.json")}
            for i, c in sorted(curves.items())]}, indent=2))
        return
    from kickctl.evaluation import curve_points

    first = next(iter(curves.values()))
    _out(f"run {run.path}: learning curves of {len(curves)} episode(s) ({first['mode']}, tolerance "
         f"{first['tolerance']:g} m); * the final model, at the episode's last trial (the curve ends there)")
    _out(f"{'episode':>7} {'trials':>7} {'n':>4} {'mean':>8} {'median':>8} {'worst':>8} {'success':>8}")
    for i, c in sorted(curves.items()):
        for p in curve_points(c["points"], c["trials_logged"]):
            if p["n"] == 0:
                _out(f"{i:>7} {p['trials']:>7} {0:>4} {'(no model yet: no feasible demonstration)':>35}")
                continue
            _out(f"{i:>7} {str(p['trials']) + ('*' if p['final'] else ' '):>7} {p['n']:>4} {p['mean_error']:>8.4f} "
                 f"{p['median_error']:>8.4f} {p['worst_error']:>8.4f} {p['success_rate']:>8.1%}")


# ---------------------------------------------------------------------------
# compare-runs
# ---------------------------------------------------------------------------

def _print_comparison(result: dict, table: dict | None, json_out: bool) -> None:
    """``compare-runs``: the runs' statistics and tests, or a sweep's table; the curves' medians."""
    from kickctl.comparison import format_comparison, format_sweep, format_tests

    if json_out:
        _out(json.dumps(jsonable({"sweep": table, **result} if table else result), indent=2))
    elif table is not None:
        _out(f"sweep {table['sweep']} ({table['status']}): {len(table['cells'])} cell(s)")
        _out(format_sweep(table))
        for line in format_tests(result):  # the rank tests between cells, as --format markdown has them
            _out(line)
        if "plot" in result:
            _out(f"plot {result['plot']}")
    else:
        _out(format_comparison(result))
    if "curves" in result and not json_out:
        _out("evaluation mean error (m) after t trials: median [IQR] over episodes")
        for name, rows in result["curves"].items():
            _out(f"  {name}: " + ("; ".join(f"{r['trials']}: {r['median']:.3g} [{r['q25']:.3g}, {r['q75']:.3g}]"
                                            for r in rows if r["n"]) or "no curves"))
        _out(f"curves {result['curves_plot']}")


# ---------------------------------------------------------------------------
# replay
# ---------------------------------------------------------------------------

def _print_replay(run: Run, episode: int, rec, backend: str, replayed: dict, diffs: list[str], gif: str | None,
                  on_hardware: bool, json_out: bool) -> None:
    """``replay``: a logged trial's outcome beside the replayed one, and where they differ."""
    logged, trial = rec.outcome, rec.trial
    identical = not diffs
    if json_out:
        _out(json.dumps({"run": str(run.path), "episode": episode, "trial": trial, "kind": rec.kind,
                         "stage": rec.stage_name, "x0": rec.to_json()["x0"], "h": rec.to_json()["h"],
                         "logged": logged, "replayed": replayed, "identical": identical,
                         "differences": diffs, "render": gif}, indent=2))
        return
    _out(f"trial {trial} of episode {episode} ({rec.kind}, stage {rec.stage_name}) "
         f"on the {backend} backend")

    def fmt(v):
        if isinstance(v, list):
            return "[" + ", ".join("null" if x is None else f"{x:.6g}" if isinstance(x, float) else str(x) for x in v) + "]"
        return str(v)

    _out(f"{'':<16} {'logged':<40} {'replayed':<40}")
    for k in ("feasible", "reason", "contact", "reached_plane", "in_goal", "launch_velocity", "crossing"):
        mark = "" if logged.get(k) == replayed.get(k) else "  <- differs"
        _out(f"{k:<16} {fmt(logged.get(k)):<40} {fmt(replayed.get(k)):<40}{mark}")
    _out(f"identical: {'yes' if identical else 'no (' + ', '.join(diffs) + ')'}"
         + (" -- expected on a cell: its tracker noise and its kicks are its own" if on_hardware and diffs else ""))
    if gif:
        _out(f"render {gif}")
