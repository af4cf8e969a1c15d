"""Figures of runs (matplotlib, Agg backend, PNG files): every figure kickctl draws, on shared axes helpers.

* :func:`goals_figure`: the paper's Figures 1 and 3: goal points as ``x``, the
  results as ``o``, each pair linked, for the last stage's goals (with the
  training order written beside each goal for one-stage tasks such as the stand).
* :func:`errors_figure`: error against trial, stage boundaries and tolerances marked.
* :func:`evaluation_figure`: the evaluation kicks of one episode, goal x / result o.
* :func:`comparison_figure`: box plots of trials to learn and evaluation error, and
  learning curves (fraction of episodes that have learned every stage by trial t), for several runs.
* :func:`scaling_figure`: metrics (mean ± standard error) against a number, such as the
  dimension of a task, one line per series.
* :func:`sweep_heatmap`: a two-key sweep's cells as heat maps.
* :func:`curves_figure`: evaluation error against trials (anytime evaluation), median and
  interquartile band over episodes, for several runs.
* :func:`box_figure`, :func:`learned_figure`: those box plots (with worst-case error, and
  reference lines) and the fraction-learned curves alone, as the studies (:mod:`kickctl.studies`) draw them.
* :func:`kicks_figure`: every episode's evaluation kicks pooled (the paper's Figure-1 view).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from kickctl.runs import EVALUATION_JSON, Run

__all__ = ["run_figures", "goals_figure", "errors_figure", "evaluation_figure", "comparison_figure", "sweep_heatmap",
           "curves_figure", "scaling_figure", "box_figure", "learned_figure", "kicks_figure"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _title(ax, text: str, fontsize: float = 9) -> None:
    """``ax``'s title, broken after its commas and colons into lines the figure's width holds
    (a long title is not clipped; a phrase such as ``mean error 0.1 m`` stays on one line)."""
    import re

    width = max(int(ax.figure.get_figwidth() * 72 / (0.6 * fontsize) * 0.9), 20)  # characters of ~0.6 em
    lines = []
    for part in text.split("\n"):
        line = ""
        for piece in re.split(r"(?<=[:,]) ", part):
            if line and len(line) + 1 + len(piece) > width:
                lines.append(line)
                line = piece
            else:
                line = f"{line} {piece}" if line else piece
        lines.append(line)
    ax.set_title("\n".join(lines), fontsize=fontsize)


def _save(fig, path: Path | str, dpi: int = 110) -> Path:
    """Lay out, write (making the folder) and close a figure; its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    _plt().close(fig)
    return path


def _task(run: Run):
    """The run's task as its regimen has it (a moved goal drawn where it was)."""
    from kickctl.regimen import load_regimen
    from kickctl.tasks import task_of

    return task_of(load_regimen(run.regimen_yaml))


def _yz(values, task) -> tuple[float, float] | None:
    if values is None:
        return None
    iy, iz = task.xf_index(("y", "z"))
    y, z = values[iy], values[iz]
    if y is None or z is None or not (math.isfinite(y) and math.isfinite(z)):
        return None
    return float(y), float(z)


def _goal_mouth(ax, task) -> None:
    g = task.goal
    ax.plot([-g.width / 2, -g.width / 2, g.width / 2, g.width / 2], [0, g.height, g.height, 0], color="0.3", lw=2)
    ax.axhline(0, color="0.6", lw=0.8)
    ax.set_xlabel("y (m), goal plane")
    ax.set_ylabel("z (m)")
    ax.set_aspect("equal", adjustable="datalim")


def _mouth_figsize(task) -> tuple[float, float]:
    """A figure size for the goal mouth: wide for a wide goal (the FIFA goal), else nearly square."""
    return (7, 3.6) if task.goal.width > 2 * task.goal.height else (6, 4)


def _pairs(ax, pairs, *, order: bool, label_targets: str, label_results: str, size: float | None = None) -> None:
    """Goal x / result o, each pair linked; a goal without a result (infeasible) is marked red."""
    from matplotlib.collections import LineCollection

    links = [[t, r] for t, r in pairs if r is not None]
    if links:  # one collection, not a line per pair: the same picture, drawn in a fraction of the time
        ax.add_collection(LineCollection(links, colors="0.55", linewidths=0.8 if size is None else 0.5, zorder=1))
    if order:
        for k, (t, _) in enumerate(pairs):
            ax.annotate(str(k + 1), t, textcoords="offset points", xytext=(4, 4), fontsize=7, color="tab:blue")
    if pairs:
        ts = np.array([p[0] for p in pairs])
        ax.scatter(ts[:, 0], ts[:, 1], marker="x", color="tab:blue", s=size, label=label_targets, zorder=2)
        rs = np.array([p[1] for p in pairs if p[1] is not None])
        if len(rs):
            ax.scatter(rs[:, 0], rs[:, 1], marker="o", facecolors="none", edgecolors="tab:red", s=size,
                       label=label_results, zorder=3)
        missed = np.array([p[0] for p in pairs if p[1] is None])
        if len(missed):
            ax.scatter(missed[:, 0], missed[:, 1], marker="x", color="tab:red", s=4 * (size or 9),
                       label="no crossing (infeasible)", zorder=4)
        ax.legend(loc="upper right", fontsize=8)


def _evaluation_pairs(kicks) -> list:
    """(target, crossing or None) of evaluation kick records (None: infeasible)."""
    pairs = []
    for k in kicks:
        c = k.get("crossing")
        pairs.append((tuple(k["target"]), tuple(c) if k.get("feasible") and c and None not in c else None))
    return pairs


def goals_figure(run: Run, episode: int, path: Path) -> Path | None:
    """Goal x / result o pairs of the last stage's goal trials (training order for one-stage regimens)."""
    records = run.trials(episode)
    if not records:
        return None
    task = _task(run)
    last = max(r.stage for r in records)
    one_stage = all(r.stage == 0 for r in records)
    pairs = []
    for r in records:
        if r.stage != last or r.kind != "goal":
            continue
        t = _yz(r.xf_target, task)
        if t is None:
            continue
        pairs.append((t, _yz(r.xf, task) if r.feasible else None))
    plt = _plt()
    fig, ax = plt.subplots(figsize=_mouth_figsize(task))
    _goal_mouth(ax, task)
    name = records[-1].stage_name
    _pairs(ax, pairs, order=one_stage, label_targets="goal", label_results="result")
    _title(ax, f"{run.path.name} episode {episode}: goals of stage {name!r}"
           + (" (numbers: training order)" if one_stage else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def errors_figure(run: Run, path: Path, episodes: Sequence[int] | None = None) -> Path | None:
    """Error against trial for up to ten episodes; stage boundaries and tolerances of the first."""
    from kickctl.regimen import load_regimen

    reg = load_regimen(run.regimen_yaml)
    eps = list(episodes if episodes is not None else range(min(run.episodes(), 10)))
    logs = {i: run.trials(i) for i in eps}
    logs = {i: r for i, r in logs.items() if r}
    if not logs:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.8))
    first = min(logs)
    for i, recs in logs.items():
        t = np.array([r.trial for r in recs])
        e = np.array([np.nan if r.error is None else r.error for r in recs], float)
        e = np.maximum(e, min(s.tolerance for s in reg.stages) * 1e-3)
        ok = np.array([r.success for r in recs])
        alpha = 1.0 if i == first else 0.35
        ax.plot(t, e, lw=0.7, color="tab:blue" if i == first else "0.5", alpha=alpha,
                label=f"episode {i}" if i == first else None)
        if i == first:
            ax.scatter(t[ok], e[ok], s=8, color="tab:green", zorder=3, label="success")
            bad = ~np.isfinite(e)
            if bad.any():
                ax.scatter(t[bad], np.full(bad.sum(), np.nanmax(e) if np.isfinite(e).any() else 1.0), marker="v",
                           s=10, color="tab:red", label="infeasible")
    recs = logs[first]
    stages = [r.stage for r in recs]
    starts = [0] + [k for k in range(1, len(stages)) if stages[k] != stages[k - 1]]
    for k, (a, b) in enumerate(zip(starts, starts[1:] + [len(stages)])):
        s = stages[a]
        if a > 0:
            ax.axvline(a - 0.5, color="k", lw=0.8, ls="--")
        spec = reg.stages[s]
        ax.hlines(spec.tolerance, a, b - 1 if b - 1 > a else a + 0.5, color="tab:orange", lw=1)
        ax.annotate(spec.name, (a, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -10 - 10 * (k % 2)),
                    textcoords="offset points", fontsize=8)
    ax.set_yscale("log")
    # a demonstration aimed exactly at its own outcome has error ~1e-13: keep the axis on the tolerances
    floor = min(s.tolerance for s in reg.stages) * 1e-3
    top = max((r.error for rs in logs.values() for r in rs if r.error is not None), default=1.0)
    ax.set_ylim(floor, max(top * 2, floor * 10))
    ax.set_xlabel("trial")
    ax.set_ylabel("error (stage units: m/s or m)")
    ax.set_title(f"{run.path.name}: error against trial (dashed: stage boundaries, orange: tolerance)", fontsize=9)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def evaluation_figure(run: Run, episode: int, path: Path | None = None, file: str = EVALUATION_JSON) -> Path | None:
    """The evaluation kicks of one episode (its ``file``, default the regimen's own): goal x, result o,
    pairs linked; the title names the evaluation's mode, n and seed."""
    ev = run.evaluation(episode, file)
    if ev is None:
        return None
    task = _task(run)
    run.figures.mkdir(exist_ok=True)
    stem = Path(file).stem
    path = Path(path) if path is not None else run.figures / f"{stem}-{episode:03d}.png"
    pairs = _evaluation_pairs(ev["conditions"])
    plt = _plt()
    fig, ax = plt.subplots(figsize=_mouth_figsize(task))
    _goal_mouth(ax, task)
    _pairs(ax, pairs, order=False, label_targets="goal", label_results="result")
    _title(ax, f"{run.path.name} episode {episode}: evaluation, {ev.get('mode')}, seed {ev.get('seed')}\n"
               f"mean error {ev['mean_error']:.3g} m, success {ev['success_rate']:.0%} "
               f"(n={ev['n']}, {ev['n_infeasible']} infeasible)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_figures(run: Run) -> list[Path]:
    """The run's standard figures, in ``RUN/figures/``; returns the paths written."""
    run.figures.mkdir(exist_ok=True)
    out = []
    for p in (goals_figure(run, 0, run.figures / "goals.png"), errors_figure(run, run.figures / "errors.png")):
        if p is not None:
            out.append(p)
    return out


def comparison_figure(runs: Sequence[Run], path: Path | str) -> Path:
    """Box plots (trials to learn, evaluation mean error) and learning curves of several runs."""
    from kickctl.comparison import episode_metrics

    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    names = [r.path.name for r in runs]
    rows = [episode_metrics(r) for r in runs]
    for ax, metric in zip(axes[:2], ("trials_total", "mean_error")):
        _boxes(ax, names, _per_episode(rows, metric), BOX_METRICS[metric])
    _curves(axes[2], names, rows)
    axes[2].set_title("learning curves", fontsize=9)
    return _save(fig, path)


def sweep_heatmap(table: dict, path: Path | str) -> Path:
    """Heat maps of a two-key sweep: mean trials to learn and mean evaluation error per cell.

    ``table`` is :func:`kickctl.comparison.sweep_table`'s result; its ``keys`` must be
    two (grid keys, or the regimen and one grid key).
    """
    import numpy as np

    from kickctl.comparison import cell_label

    keys = table["keys"]
    if len(keys) != 2:
        raise ValueError(f"a heat map needs a sweep over two keys (this one has {len(keys)}: {', '.join(keys) or 'none'})")
    rows = table["cells"]
    ys = list(dict.fromkeys(cell_label(r, keys[0]) for r in rows))
    xs = list(dict.fromkeys(cell_label(r, keys[1]) for r in rows))
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(4.5 + 1.2 * len(xs) * 2, 1.6 + 0.6 * len(ys)))
    for ax, metric, title, fmt in ((axes[0], "trials_total", "trials to learn (mean)", "{:.0f}"),
                                   (axes[1], "mean_error", "evaluation mean error (m, mean)", "{:.3g}")):
        grid = np.full((len(ys), len(xs)), np.nan)
        for r in rows:
            d = r["metrics"][metric]
            if d["n"]:
                grid[ys.index(cell_label(r, keys[0])), xs.index(cell_label(r, keys[1]))] = d["mean"]
        im = ax.imshow(grid, cmap="viridis_r", aspect="auto")
        for (i, j), v in np.ndenumerate(grid):
            if np.isfinite(v):
                ax.text(j, i, fmt.format(v), ha="center", va="center", fontsize=8,
                        color="white" if v > np.nanmean(grid) else "black")
        ax.set_xticks(range(len(xs)), xs, fontsize=8)
        ax.set_yticks(range(len(ys)), ys, fontsize=8)
        ax.set_xlabel(keys[1], fontsize=8)
        ax.set_ylabel(keys[0], fontsize=8)
        ax.set_title(title, fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.8)
    return _save(fig, path)


def curves_figure(runs: Sequence[Run], path: Path | str, *, labels: Sequence[str] | None = None,
                  metric: str = "mean_error", title: str | None = None,
                  levels: Sequence[float] = ()) -> Path:
    """Learning curves of several runs on one figure: the median over episodes of the evaluation
    ``metric`` against trials, with the interquartile band (from each episode's ``curve.json``,
    :func:`kickctl.comparison.run_curves`); log axes, ``levels`` drawn as dashed lines."""
    from kickctl.comparison import run_curves

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.4))
    labels = list(labels) if labels is not None else [r.path.name for r in runs]
    for run, label in zip(runs, labels):
        rows = [r for r in run_curves(run, metric) if r["n"]]
        if not rows:
            continue
        t = np.array([r["trials"] for r in rows], float)
        med = np.array([r["median"] for r in rows], float)
        (line,) = ax.plot(t, med, marker="o", ms=3, lw=1.4, label=f"{label} (n={max(r['n'] for r in rows)})")
        ax.fill_between(t, [r["q25"] for r in rows], [r["q75"] for r in rows], color=line.get_color(), alpha=0.18,
                        lw=0)
    for level in levels:
        ax.axhline(level, color="0.4", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("trials (demonstrations included)")
    ax.set_ylabel(f"evaluation {metric.replace('_', ' ')} (m): median, IQR band")
    ax.grid(True, which="both", color="0.9", lw=0.5)
    ax.legend(fontsize=7)
    ax.set_title(title or "learning curves: evaluation error against trials", fontsize=9)
    return _save(fig, path)


def scaling_figure(points: Sequence[dict], path: Path | str, *, x_label: str, metrics: dict[str, str],
                   identity: Sequence[str] = ()) -> Path:
    """One panel per metric: its mean ± standard error against a number, one line per series.

    ``points`` are ``{"series": label, "x": number, metric: describe-dict, ...}`` with, for each
    key of ``metrics`` (metric -> panel title), a :func:`kickctl.comparison.describe` result. The
    panels of the metrics in ``identity`` have the line ``y = x`` drawn dashed (a calibration curve's).
    """
    plt = _plt()
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.3 * len(metrics), 3.6), squeeze=False)
    labels = list(dict.fromkeys(p["series"] for p in points))
    for ax, (metric, title) in zip(axes[0], metrics.items()):
        for k, label in enumerate(labels):
            mine = sorted((p for p in points if p["series"] == label and p[metric]["n"]), key=lambda p: p["x"])
            if not mine:
                continue
            xs = [p["x"] + 0.04 * (k - (len(labels) - 1) / 2) for p in mine]
            ys = [p[metric]["mean"] for p in mine]
            es = [p[metric]["se"] or 0.0 for p in mine]
            ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, label=label)
        if metric in identity:
            xs = sorted({p["x"] for p in points})
            ax.plot([xs[0], xs[-1]], [xs[0], xs[-1]], "k--", lw=0.8, label="y = x")
        ax.set_xticks(sorted({p["x"] for p in points}))
        ax.set_xlabel(x_label, fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    return _save(fig, path)


# -- figures over the episodes of several runs (the results report's) ------------------------

#: The per-episode metrics :func:`box_figure` can show, with their panel titles.
BOX_METRICS = {"trials_total": "trials to learn (the budget if not converged)",
               "mean_error": "evaluation mean error (m)",
               "worst_error": "evaluation worst-case error (m)"}


def _per_episode(rows, metric: str) -> list[list[float]]:
    return [[x[metric] for x in rr if x[metric] is not None] for rr in rows]


def _boxes(ax, names, data, title: str, *, reference: float | None = None, reference_label: str = "reference",
           log: bool = False) -> None:
    """One box per run on ``ax`` (a run without values keeps its place); a dashed line at ``reference``."""
    ax.boxplot([d if d else [math.nan] for d in data], tick_labels=names)
    if log and any(v > 0 for d in data for v in d):
        ax.set_yscale("log")
    if reference is not None:
        ax.axhline(reference, color="tab:red", lw=0.8, ls="--", label=reference_label)
        ax.legend(fontsize=7)
    ax.set_title(title, fontsize=9)
    ax.tick_params(axis="x", labelsize=7)
    for t in ax.get_xticklabels():
        t.set_rotation(35)
        t.set_ha("right")


def _curves(ax, names, rows, *, reference: float | None = None, reference_label: str = "reference") -> None:
    """Learning curves (:func:`kickctl.comparison.learning_curve`) of several runs on ``ax``."""
    from kickctl.comparison import learning_curve

    for name, rr in zip(names, rows):
        if rr:
            t, f = learning_curve(rr)
            ax.step(t, f, where="post", label=f"{name} (n={len(rr)})")
    if reference is not None:
        ax.axvline(reference, color="tab:red", lw=0.8, ls="--", label=reference_label)
    ax.set_xlabel("trials (demonstrations included)")
    ax.set_ylabel("fraction of episodes that have learned")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=7)


def box_figure(runs: Sequence[Run], path: Path | str, *, metrics: Sequence[str] = tuple(BOX_METRICS),
               names: Sequence[str] | None = None, references: dict[str, float] | None = None,
               reference_label: str = "reference", title: str | None = None, dpi: int = 90) -> Path:
    """Box plots over each run's episodes, one panel per metric.

    Parameters
    ----------
    runs : sequence of Run
    path : path
        The PNG to write (its folder is made).
    metrics : sequence of str
        Keys of :data:`BOX_METRICS`; the error metrics are drawn on a log scale.
    names : sequence of str, optional
        A label per run (default: the run directories' names).
    references : dict, optional
        metric -> a value drawn as a dashed line labelled ``reference_label``.
    title : str, optional
    """
    from kickctl.comparison import episode_metrics

    plt = _plt()
    fig, axes = plt.subplots(1, len(metrics), figsize=(5 * len(metrics), 4.6), squeeze=False)
    names = list(names) if names is not None else [r.path.name for r in runs]
    rows = [episode_metrics(r) for r in runs]
    for ax, metric in zip(axes[0], metrics):
        _boxes(ax, names, _per_episode(rows, metric), BOX_METRICS[metric],
               reference=(references or {}).get(metric), reference_label=reference_label,
               log=metric != "trials_total")
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(fig, path, dpi)


def learned_figure(runs: Sequence[Run], path: Path | str, *, names: Sequence[str] | None = None,
                  reference: float | None = None, reference_label: str = "reference", title: str | None = None,
                  dpi: int = 90) -> Path:
    """Learning curves of several runs: the fraction of episodes that have learned every stage by trial t.

    ``reference`` (trials) is drawn as a dashed vertical line labelled ``reference_label``.
    """
    from kickctl.comparison import episode_metrics

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.8))
    names = list(names) if names is not None else [r.path.name for r in runs]
    _curves(ax, names, [episode_metrics(r) for r in runs], reference=reference, reference_label=reference_label)
    if title:
        ax.set_title(title, fontsize=9)
    return _save(fig, path, dpi)


def kicks_figure(run: Run, path: Path | str, *, file: str = "evaluation.json", limit: int = 600,
                 name: str | None = None, dpi: int = 90) -> Path | None:
    """The paper's Figure-1 view of every episode's evaluation kicks, pooled.

    Goal points as x and where the ball crossed the goal plane as o, each pair
    linked, infeasible kicks marked; the first ``limit`` kicks of the episodes'
    ``file`` evaluations in episode order (the title says how many of how many,
    and the median error over all of them). None if no episode holds one.
    """
    from kickctl.comparison import evaluation_stats

    kicks = evaluation_stats(run, file)["kicks"]
    if not kicks:
        return None
    task = _task(run)
    shown = kicks[:limit]
    plt = _plt()
    fig, ax = plt.subplots(figsize=_mouth_figsize(task))
    _goal_mouth(ax, task)
    _pairs(ax, _evaluation_pairs(shown), order=False, label_targets="goal", label_results="crossing", size=6)
    median = float(np.median([k["error"] for k in kicks]))
    ax.set_title(f"{name or run.path.name}: evaluation goals (x) and crossings (o), {len(shown)} of {len(kicks)} "
                 f"kicks; median error {median:.2f} m", fontsize=8)
    return _save(fig, path, dpi)
