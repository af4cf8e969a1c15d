"""The paper study's Markdown tables and lines: one thing, each made from the gathered rows alone.

The rows are :func:`.cells.gather`'s (their statistics, and their runs' records for the trial
spending); nothing here trains or evaluates: the main table, the targets, the rank tests,
the claims, the defaults, the trial spending, the stages, what ran, the kicks.
"""

from __future__ import annotations

import math

import numpy as np

from kickctl.format import fmt_mean, fmt_median_iqr, fmt_p
from kickctl.studies.paper.cells import (DEFAULT_TARGETS, PAPER, STAGED_GP_BUDGET, STRETCH, VARIANTS, SweepPlan,
                                         sweep_commands)

__all__ = ["main_table", "target_lines", "stand_paper_lines", "TUNED_PAIRS", "HELDOUT_PAIRS", "tests_lines",
           "seed_lines", "claims_lines", "DEFAULT_AGAINST", "default_lines", "spending_lines", "stage_evidence",
           "sweep_lines", "kick_bins"]


def _sig(x: dict) -> str:
    return "-" if x.get("p") is None else ("yes" if x["p"] < 0.05 else "no")


def _minutes(seconds) -> str:
    return "-" if seconds is None or not math.isfinite(seconds) else f"{seconds / 60:.1f} min"


def main_table(results: list[dict]) -> list[str]:
    lines = ["| regimen | role | episodes | converged | trials to learn: mean ± s.e. | median [IQR] | "
             "per stage: mean (median) | demonstrations | eval mean error (m) | eval worst-case error (m) | "
             "eval success rate | training: worker time (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        s = r["stats"]
        m = s["metrics"]
        per_stage = "; ".join(f"{k} {d['mean']:.0f} ({d['median']:.0f})" for k, d in s["trials_by_stage"].items()
                              if d["n"])
        lines.append(
            f"| `{r['variant'].key}` | {r['variant'].role} | {s['episodes']} | {s['converged']}/{s['episodes']} | "
            f"{fmt_mean(m['trials_total'], 1, fixed=True)} | {fmt_median_iqr(m['trials_total'])} | {per_stage} | "
            f"{fmt_mean(m['demonstrations'], 2)} | {fmt_mean(m['mean_error'], 3)} | {fmt_mean(m['worst_error'], 3)} | "
            f"{fmt_mean(m['success_rate'], 2)} | {r['worker_time']:.0f} |")
    return lines


def _get(results, key):
    return next((r for r in results if r["variant"].key == key), None)


def _val(r, metric):
    return r["stats"]["metrics"][metric]["mean"] if r else None


def target_lines(heldout: list[dict], sweeps: dict[str, dict]) -> list[str]:
    """The issue's targets (:data:`PAPER`, :data:`STRETCH`), judged on the held-out rows; the sweep-time
    target on each rolling sweep."""
    def row(label, value, op, bound, unit="", unlearned=0, episodes=0):
        if value is None or not math.isfinite(value):
            return f"| {label} | {op} {bound:g}{unit} | - | not run |"
        ok = value <= bound if op == "<=" else value < bound
        if unlearned:   # an episode cut at the budget did not learn: the mean is a lower bound, never "met"
            ok = False
            label += f" ({unlearned} of {episodes} episodes stopped at the budget unlearned: the mean is a lower bound)"
        return f"| {label} | {op} {bound:g}{unit} | {value:.3g}{unit} | {'met' if ok else '**not met**'} |"

    def judged(prefix, key, bounds, task, points=True, strict=None):
        r = _get(heldout, key)
        pe = (r or {}).get("paper_eval") if points else None
        stand = task == "stand"
        strict = stand if strict is None else strict
        op_error = "<" if strict else "<="   # the paper: "under 10 cm" (stand), "0.35 m" (rolling)
        names = {"trials_total": "trials", "mean_error": "mean error", "worst_error": "mean worst case"}
        out, points = [], []
        for metric, bound in bounds:
            op, unit, where = ("<=", "", "") if metric == "trials_total" else (
                op_error, " m", " (30 random targets)" if stand else "")
            cut = r["stats"]["episodes"] - r["stats"]["converged"] if r and metric == "trials_total" else 0
            out.append(row(f"{prefix}`{key}` {names[metric]}{where}", _val(r, metric), op, bound, unit,
                           cut, r["stats"]["episodes"] if r else 0))
            if stand and points and metric != "trials_total":
                points.append(row(f"{prefix}`{key}` {names[metric]} (paper's 5 points)",
                                  pe["metrics"][metric]["mean"] if pe else None, op, bound, unit))
        return out + points

    lines = ["| target | bound | measured (mean over held-out episodes) | |", "|---|---|---|---|"]
    for task, keys in (("rolling", ("paper-4stage", "paper-4stage-improved", "one-stage-improved", "one-stage-gp",
                                    "paper-4stage-gp")),
                       ("stand", ("stand-kick-noisy", "stand-kick-noisy-improved", "stand-kick-noisy-gp"))):
        bounds = [(m, PAPER[task]["trials" if m == "trials_total" else m])
                  for m in ("trials_total", "mean_error", "worst_error")]
        for key in keys:
            lines += judged("", key, bounds, task)
    # issue 6: "the whole 100-episode rolling-task sweep runs in under 20 minutes" on this machine:
    # each rolling sweep (the as-specified and both improved regimens), trained and evaluated
    for name in ("rolling", "heldout-rolling"):
        if (s := sweeps.get(name)) is not None:
            rec = s["sweep"].record
            t = s["paper"].get("train_wall", math.nan) + s["paper"].get("eval_wall", math.nan)
            lines.append(row(f"sweep `{name}` ({len(rec['cells'])} regimen(s) x {rec['episodes']} episodes), "
                             "train + evaluate (wall)", t / 60, "<", 20, " min"))
    for task, keys in (("rolling", ("paper-4stage-improved", "one-stage-improved", "one-stage-gp")),
                       ("stand", ("stand-kick-noisy-improved", "stand-kick-noisy-gp"))):
        for key in keys:
            lines += judged("stretch: ", key, [("trials_total", STRETCH[task]["trials"]),
                                               ("mean_error", STRETCH[task]["mean_error"])], task)
    for key, bounds in DEFAULT_TARGETS.items():   # issue 20: "<= 1.5 cm", so not strict
        v = next(v for v in VARIANTS if v.key == key)
        lines += judged("default: ", key, list(bounds.items()), v.task, points=False, strict=False)
    return lines


def stand_paper_lines(results: list[dict]) -> list[str]:
    """The stand task judged as the paper judged it: the middle and four corners of the goal."""
    rows = [r for r in results if r.get("paper_eval")]
    if not rows:
        return []
    lines = ["| regimen | seed | episodes | mean error (m) | worst-case error (m) | success rate | "
             "infeasible per episode |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        pe = r["paper_eval"]["metrics"]
        lines.append(f"| `{r['variant'].key}` | {r['plan'].seed} | {pe['mean_error']['n']} | "
                     f"{fmt_mean(pe['mean_error'], 2)} | {fmt_mean(pe['worst_error'], 2)} | {fmt_mean(pe['success_rate'], 2)} | "
                     f"{fmt_mean(pe['n_infeasible'], 2)} |")
    return lines


#: Neighbouring rows of the seed-0 table (the ladder: one change at a time) and the ablations.
TUNED_PAIRS = [
    ("paper-4stage", "no-decomposition", "decomposition vs one 4-D stage"),
    ("paper-4stage", "no-randomness", "randomness (eta, mu) vs none"),
    ("paper-4stage", "zero-beat", "directed random vs zero-beat"),
    ("paper-4stage", "paper-4stage-improved", "as specified vs improved"),
    ("paper-4stage", "ladder-h", "all h vs each stage's own h"),
    ("ladder-h", "ladder-h-x0", "stages 3-4 blind to x0 vs seeing it"),
    ("ladder-h-x0", "ladder-4-walk", "ladder-h-x0 vs walk step, mu, tolerances"),
    ("ladder-4-walk", "paper-4stage-improved", "four stages: uniform vs spread goals + >= 10 neighbours"),
    ("no-decomposition", "ladder-one-walk", "one stage: walk step, tolerance, prowess 10"),
    ("ladder-one-walk", "ladder-one-spread", "one stage: spread goals"),
    ("ladder-one-spread", "one-stage-improved", "one stage: fits of >= 10 neighbours"),
    ("paper-4stage-improved", "one-stage-improved", "improved: four stages vs one"),
    ("no-decomposition", "one-stage-improved", "one stage: as shipped vs improved"),
    ("stand-kick", "stand-kick-noisy", "stand: tracker noise off vs on"),
    ("stand-kick-noisy", "ladder-stand-walk", "stand, noisy: walk step"),
    ("ladder-stand-walk", "ladder-stand-demos", "stand, noisy: loft-spanning demonstrations"),
    ("ladder-stand-demos", "stand-kick-noisy-improved", "stand, noisy: prowess 5 vs 8"),
    ("stand-kick-noisy", "stand-kick-noisy-improved", "stand, noisy: as specified vs improved"),
] + [
    ("one-stage-improved", "one-stage-gp", "one stage: LWR (improved) vs the default GP"),
    ("paper-4stage-improved", "paper-4stage-gp", f"four stages: LWR (improved) vs GP (budget {STAGED_GP_BUDGET})"),
    ("paper-4stage-gp", "one-stage-gp", "GP: four stages vs one"),
    ("stand-kick-noisy-improved", "stand-kick-noisy-gp", "stand, noisy: LWR (improved) vs the default GP"),
]
#: The same comparisons of the improved regimens and of the default learner on the held-out seed.
HELDOUT_PAIRS = [
    ("paper-4stage", "paper-4stage-improved", "as specified vs improved"),
    ("paper-4stage-improved", "one-stage-improved", "improved: four stages vs one"),
    ("paper-4stage", "one-stage-improved", "as specified vs one stage improved"),
    ("stand-kick-noisy", "stand-kick-noisy-improved", "stand, noisy: as specified vs improved"),
] + TUNED_PAIRS[-4:]


def _test_row(ra: dict, rb: dict, what: str, a: str, b: str) -> str:
    from kickctl.comparison import pair_test

    tests = pair_test(ra["stats"]["per_episode"], rb["stats"]["per_episode"])
    t, e = tests["trials_total"], tests["mean_error"]
    return (f"| {what} | `{a}` | `{b}` | {_val(ra, 'trials_total'):.0f} / {_val(rb, 'trials_total'):.0f} | "
            f"{ra['stats']['converged']}/{ra['stats']['episodes']} / "
            f"{rb['stats']['converged']}/{rb['stats']['episodes']} | {fmt_p(t)} | "
            f"{_val(ra, 'mean_error'):.3g} / {_val(rb, 'mean_error'):.3g} | {fmt_p(e)} | {_sig(t)}, {_sig(e)} |")


_TEST_HEAD = ["| comparison | a | b | trials a / b (mean) | converged a / b | p (trials) | "
              "mean error a / b (m) | p (mean error) | significant at 0.05: trials, error |",
              "|---|---|---|---|---|---|---|---|---|"]


def tests_lines(results: list[dict], pairs) -> list[str]:
    """Rank tests of the ``(a, b, what)`` pairs whose rows both ran (nothing when none did)."""
    rows = [_test_row(_get(results, a), _get(results, b), what, a, b) for a, b, what in pairs
            if _get(results, a) is not None and _get(results, b) is not None]
    return _TEST_HEAD + rows if rows else ["(no pair of these rows ran)"]


def seed_lines(tuned: list[dict], heldout: list[dict]) -> list[str]:
    """Each held-out row against the same regimen on the tuning seed: does the tuning carry over?"""
    rows = [_test_row(rt, rh, f"`{rh['variant'].key}`: seed {rt['plan'].seed} vs held-out seed "
                                f"{rh['plan'].seed}", rh["variant"].key, rh["variant"].key)
            for rh in heldout if (rt := _get(tuned, rh["variant"].key)) is not None]
    return _TEST_HEAD + rows if rows else ["(no row ran on both seeds)"]


def claims_lines(tuned: list[dict], heldout: list[dict]) -> list[str]:
    """The paper's two claims the ablations test (seed 0, where the ablations ran), and the comparison
    of the improved regimens judged on the held-out seed."""
    def conv(r):
        return f"{r['stats']['converged']}/{r['stats']['episodes']} converged"

    from kickctl.comparison import pair_test

    def p(a, b, metric="trials_total"):
        return fmt_p(pair_test(a["stats"]["per_episode"], b["stats"]["per_episode"])[metric])

    lines = []
    spec, nd = _get(tuned, "paper-4stage"), _get(tuned, "no-decomposition")
    imp, one = _get(heldout, "paper-4stage-improved"), _get(heldout, "one-stage-improved")
    if spec and nd:
        holds = _val(spec, "trials_total") < _val(nd, "trials_total")
        lines.append(
            f"* *Decomposition needs fewer trials than one 4-D stage*: **{'holds' if holds else 'does not hold'} "
            f"on our scene**. As specified (seed {spec['plan'].seed}), four stages took "
            f"{_val(spec, 'trials_total'):.0f} trials on average ({conv(spec)}, mean error "
            f"{_val(spec, 'mean_error'):.2f} m) against {_val(nd, 'trials_total'):.0f} for one 4-D stage "
            f"({conv(nd)}, mean error {_val(nd, 'mean_error'):.2f} m; Mann-Whitney p = {p(spec, nd)} on trials).")
        if imp and one:
            holds2 = _val(imp, "trials_total") < _val(one, "trials_total")
            lines.append(
                f"  Improved, on the held-out seed {imp['plan'].seed}, the two compare "
                f"{'the same way' if holds2 == holds else 'the other way'} "
                f"({'four stages fewer' if holds2 else 'one stage fewer'}): "
                f"{_val(imp, 'trials_total'):.0f} trials and {_val(imp, 'mean_error'):.2f} m for four stages, "
                f"{_val(one, 'trials_total'):.0f} trials and {_val(one, 'mean_error'):.2f} m for one "
                f"(p = {p(imp, one)} on trials, {p(imp, one, 'mean_error')} on mean error). "
                "Why, as far as these runs show: one stage starts from the backend's five demonstrations, "
                "which already span speed at angle 0, and learns the whole map at the tolerance it is judged "
                "on; the four stages each stop at prowess 1-5 on a projection and pass on what they did not "
                "learn (the per-stage table below: the height and width stages spend most trials, and give up "
                "goals the projections make unreachable).")
    nr, zb = _get(tuned, "no-randomness"), _get(tuned, "zero-beat")
    if spec and nr:
        better = (spec["stats"]["converged"] / spec["stats"]["episodes"] > nr["stats"]["converged"] / nr["stats"]["episodes"]
                  or _val(spec, "trials_total") < _val(nr, "trials_total"))
        zb_better = zb is not None and _val(zb, "trials_total") < _val(spec, "trials_total")
        verdict = ("does not hold" if not better else
                   "holds against eta = mu = 0, but zero-beat learning converges in fewer trials than both" if zb_better
                   else "holds")
        lines.append(
            f"* *Randomness helps convergence*: **{verdict} on our scene**. "
            f"With eta = mu = 0.02: {conv(spec)}, {_val(spec, 'trials_total'):.0f} trials; with eta = mu = 0: "
            f"{conv(nr)}, {_val(nr, 'trials_total'):.0f} trials (p = {p(spec, nr)})."
            + (f" Zero-beat learning (no practice points at all): {conv(zb)}, {_val(zb, 'trials_total'):.0f} "
               f"trials, mean error {_val(zb, 'mean_error'):.2f} m (p = {p(spec, zb)} against directed random)."
               if zb else "")
            + " As specified, every rolling variant spends most of its budget in the height and width stages, so "
              "these comparisons are between regimens that mostly do not converge; read them with the "
              "converged counts.")
    return lines


#: Each default-learner row and the LWR row it replaces (same regimen otherwise).
DEFAULT_AGAINST = (("one-stage-gp", "one-stage-improved"), ("paper-4stage-gp", "paper-4stage-improved"),
                   ("stand-kick-noisy-gp", "stand-kick-noisy-improved"))


def default_lines(tuned: list[dict], heldout: list[dict]) -> list[str]:
    """The default learner against the LWR regimen it replaces, on each seed: trials, errors, p-values
    and the paper's figures, one bullet per row and seed that ran."""
    from kickctl.comparison import pair_test, rank_test

    lines = []
    for gp_key, lwr_key in DEFAULT_AGAINST:
        for results in (heldout, tuned):
            g, lw = _get(results, gp_key), _get(results, lwr_key)
            if g is None or lw is None:
                continue
            a, b = lw["stats"]["per_episode"], g["stats"]["per_episode"]
            tests = pair_test(a, b) | {"worst_error": rank_test([r["worst_error"] for r in a],
                                                                [r["worst_error"] for r in b])}
            task = g["variant"].task
            unit, scale = (" cm", 100) if task == "stand" else (" m", 1)

            def err(r, metric):
                return f"{scale * _val(r, metric):.3g}{unit}"

            fewer = _val(g, "trials_total") < _val(lw, "trials_total")
            smaller = _val(g, "mean_error") < _val(lw, "mean_error")
            ref = PAPER[task]
            n_g, n_l = g["stats"]["episodes"], lw["stats"]["episodes"]
            paper_met = (g["stats"]["converged"] == n_g and _val(g, "trials_total") <= ref["trials"]
                         and _val(g, "mean_error") <= ref["mean_error"] and _val(g, "worst_error") <= ref["worst_error"])
            count = f"{n_g} episodes each" if n_g == n_l else f"{n_g} against {n_l} episodes"
            cut = (f"; an unconverged episode counts its {g['regimen'].budget}-trial budget, so its trials are "
                   "a lower bound" if g["stats"]["converged"] < n_g else "")
            lines.append(
                f"* `{gp_key}` against `{lwr_key}`, seed {g['plan'].seed} ({count}): "
                f"**{_val(g, 'trials_total'):.1f} against {_val(lw, 'trials_total'):.1f} trials** "
                f"({'fewer' if fewer else 'more'}, p = {fmt_p(tests['trials_total'])}; converged "
                f"{g['stats']['converged']}/{n_g} against "
                f"{lw['stats']['converged']}/{n_l}{cut}), **mean error {err(g, 'mean_error')} against "
                f"{err(lw, 'mean_error')}** ({'smaller' if smaller else 'larger'}, p = {fmt_p(tests['mean_error'])}), "
                f"mean worst case {err(g, 'worst_error')} against {err(lw, 'worst_error')} "
                f"(p = {fmt_p(tests['worst_error'])}). Against the paper's {ref['trials']} trials, "
                f"{scale * ref['mean_error']:g}{unit} and {scale * ref['worst_error']:g}{unit}: "
                f"{'all three met' if paper_met else '**not all met**'}.")
    return lines


def spending_lines(tuned: list[dict], heldout: list[dict]) -> list[str]:
    """Where the one-stage rows' trials went, goal by goal (:func:`kickctl.comparison.trial_spending`, mean
    over episodes), beside the least any episode of the row can take: its demonstrations and
    ``prowess`` fresh goals in a row, each reached at the first attempt."""
    from kickctl.comparison import trial_spending

    keys = [k for pair in DEFAULT_AGAINST for k in pair[::-1]]
    lines = ["| regimen | seed | trials | least possible (demonstrations + prowess) | demonstrations | fresh goals | "
             "first attempts within tolerance | more trials at goals reached | trials at goals never reached |",
             "|---|---|---|---|---|---|---|---|---|"]
    for results in (heldout, tuned):
        for key in keys:
            r = _get(results, key)
            if r is None:
                continue
            run = r["run"]
            stages = r["regimen"].stages
            if len(stages) != 1:
                continue
            per = [trial_spending(run.trials(i)) for i in range(run.episodes())]
            mean = {k: float(np.mean([x[k] for x in per])) for k in per[0]}
            lines.append(f"| `{key}` | {r['plan'].seed} | {mean['trials']:.1f} | "
                         f"{mean['demos'] + stages[0].prowess:.0f} | {mean['demos']:.3g} | {mean['fresh']:.3g} | "
                         f"{mean['first_ok'] / max(mean['fresh'], 1e-12):.0%} | {mean['reached_more']:.3g} | "
                         f"{mean['given_up']:.3g} ({mean['given_up'] / mean['trials']:.0%}) |")
    return lines if len(lines) > 2 else []


def stage_evidence(results: list[dict]) -> list[str]:
    lines = ["| regimen | seed | stage | trials: mean (median) | share of the episode's trials | "
             "goals given up per episode | limit cycles per episode |", "|---|---|---|---|---|---|---|"]
    for r in results:
        tot = r["stats"]["metrics"]["trials_total"]["mean"] or 1
        for name, d in r["stages"].items():
            t = d["trials"]
            if not t["n"]:
                continue
            lines.append(f"| `{r['variant'].key}` | {r['plan'].seed} | {name} | {t['mean']:.0f} ({t['median']:.0f}) | "
                         f"{t['mean'] / tot:.0%} | {fmt_mean(d['goals_failed'], 3)} | {fmt_mean(d['limit_cycles'], 3)} |")
    return lines


def sweep_lines(plans: list[SweepPlan], sweeps: dict[str, dict], results: list[dict], args) -> list[str]:
    """What ran: one line per sweep (seed, cells, wall times, trials per second) and the commands."""
    lines = ["| sweep | root seed | cells x episodes | status | resumed | training wall | evaluation wall | "
             "training trials | trials/s | cells trained by (min after the start) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for plan in plans:
        s = sweeps[plan.name]
        rec, pp = s["sweep"].record, s["paper"]
        n = sum(sum(x["trials_total"] or 0 for x in r["stats"]["per_episode"]) for r in results if r["plan"] is plan)
        tw = pp.get("train_wall", math.nan)
        rate = (f"{n / tw:.0f} ({1000 * tw * pp.get('jobs', 1) / n:.1f} ms per trial per worker)"
                if n and tw and math.isfinite(tw) and tw > 0 else "-")
        by = ", ".join(f"{k} {v / 60:.1f}" for k, v in sorted(pp.get("trained_by", {}).items(), key=lambda kv: kv[1]))
        resumed = len(rec.get("resumed", []))
        lines.append(f"| `{plan.name}` | {plan.seed} | {len(rec['cells'])} x {rec['episodes']} | {s['sweep'].status()} | "
                     f"{f'{resumed} time(s)' if resumed else 'no'} | "
                     f"{_minutes(tw)} | {_minutes(pp.get('eval_wall'))} | {n} | {rate} | {by or '-'} |")
    lines += ["", "Each row re-runs by hand with the same trials (from the repository's root; compare with "
              "`kickctl compare-runs runs/by-hand/NAME`):", "", "```"]
    for plan in plans:
        lines += sweep_commands(plan, args)
    lines += ["```"]
    return lines


def kick_bins(results: list[dict]) -> list[str]:
    """Where the evaluation error is: by incoming angle and speed (rolling) and by target height."""
    lines = []
    for r in results:
        task = r["variant"].task
        kicks = [c for c in r["kicks"]]
        if not kicks:
            continue
        err = np.array([c["error"] if c.get("error") is not None else np.nan for c in kicks], float)
        feas = np.array([bool(c.get("feasible")) for c in kicks])
        z = np.array([c["target"][1] for c in kicks])
        y = np.array([c["target"][0] for c in kicks])
        cells = []
        if task == "rolling":
            ang = np.array([c["x0"][1] for c in kicks])
            spd = np.array([c["x0"][0] for c in kicks])
            groups = [("angle < -0.26 (from behind)", ang < -0.26), ("abs(angle) <= 0.26", np.abs(ang) <= 0.26),
                      ("angle > 0.26 (from the goal side)", ang > 0.26), ("speed < 2", spd < 2),
                      ("speed > 3", spd > 3), ("z < 0.5", z < 0.5), ("z > 1.9", z > 1.9),
                      ("abs(y) > 3", np.abs(y) > 3)]
        else:
            groups = [("z < 0.15", z < 0.15), ("0.15 <= z <= 0.85", (z >= 0.15) & (z <= 0.85)),
                      ("z > 0.85", z > 0.85), ("abs(y) > 0.8", np.abs(y) > 0.8)]
        groups = [("all", np.ones(len(kicks), bool))] + groups
        for label, m in groups:
            if m.sum() == 0:
                continue
            e = err[m & feas]
            cells.append((label, int(m.sum()), float(np.nanmedian(e)) if e.size else math.nan,
                          float(np.nanmean(e)) if e.size else math.nan, float(1 - feas[m].mean())))
        lines.append(f"`{r['variant'].key}` ({len(kicks)} evaluation kicks over {r['stats']['episodes']} episodes):")
        lines.append("")
        lines.append("| kicks where | n | median error (m) | mean error (m) | infeasible |")
        lines.append("|---|---|---|---|---|")
        for label, n, med, mean, inf in cells:
            lines.append(f"| {label} | {n} | {med:.3f} | {mean:.3f} | {inf:.1%} |")
        lines.append("")
    return lines
