"""The RL peers study, one report: the deep-RL and evolution-strategy peers (SAC, TD3, PPO from Stable-Baselines3,
CMA-ES) against the default learner and LWR on the rolling task, evaluation error against trials to 50,000 kicks
on the analytic backend and 5,000 on PyBullet: about 3 core-hours, 1.5-2 hours on 2 cores, at the defaults
(issue 34 item 4; docs/rl-peers.md).

Usage::

    kickctl study run rl-peers --jobs 2 --out runs/rl-peers --doc docs/rl-peers.md        # the report
    kickctl study run rl-peers --jobs 2 --out runs/rl-peers --option tune=true         # tuned peers
    kickctl study run rl-peers --out /tmp/x --option budget=60 --option episodes=1 --option pybullet=false

Cells (:mod:`kickctl.study`, one root seed, episode i with the same seed in every cell): on each backend
(analytic; PyBullet unless ``pybullet=false``) a sweep ``baselines-<backend>`` of the default learner
(``regimens/one-stage-gp.yaml``) and LWR (``regimens/one-stage-improved.yaml``), each at its own budget
and stopping rule, and a sweep ``peers-<backend>`` of ``regimens/one-stage-{sac,td3,ppo,cmaes}.yaml`` with
``budget`` (analytic) or ``pybullet_budget`` kicks. Every cell is evaluated by the default regimen's
``evaluation`` block (checked: a cell whose resolved block differs gets the default's as an override, and
the report says so) at the checkpoints :data:`GRID` up to its budget and at the budget, the peers from
their policy checkpoints (``evaluate --at``: the policy at or below t, its ``policy_at``).

Cost, measured here on one core beside other work: SAC about 34 ms a kick (17 ms in a quieter moment), so
50,000 kicks is about 30 minutes an episode; TD3 (400 x 300 nets) 1.4 times SAC's in the same moment, PPO (an
update every 2,048 kicks) about 1 ms and CMA-ES under 1 ms a kick; PyBullet adds about 24 ms a kick. At the
defaults (2 episodes a cell) the analytic peers are about 2.2 core-hours (SAC's and TD3's episodes the long
ones), the PyBullet peers about 0.5, the baselines and the curves minutes: about 3 core-hours, 1.5-2 hours on 2
cores. ``tune=true`` adds :data:`TUNE_TRIALS` one-episode runs of :data:`TUNE_BUDGET` kicks per algorithm
(about 1 core-hour). Every sweep is resumed when stopped and reused
when finished (:func:`kickctl.study.run_study`'s fingerprint rule), so an interrupted invocation continues.

Hyper-parameters: the RL Zoo's defaults (:data:`kickctl.learning.rl.SB3_DEFAULTS`; CMA-ES the schema's).
``tune=true`` first runs a small Optuna search per algorithm (TPE, seeded; the defaults are its first trial)
on root seed ``tuning_seed`` (not the judging seed): SB3 over learning rate and batch size, CMA-ES over
sigma0 and popsize, each trial one episode of ``tune_budget`` kicks on the analytic backend, scored by the
mean of log10 evaluation mean error over its checkpoints; the best settings are then the peers' on both
backends (sweeps ``peers-<backend>-tuned``). Optuna comes with the ``rl`` extra.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kickctl.api import UsageError
from kickctl.format import DASH, fmt_value
from kickctl.studies import TEMPLATES
from kickctl.study import Cell, Study, run_study
from kickctl.study.common import command, flow, regimen as shipped, render, stamp, stderr_log, summary_line
from kickctl.study.common import wall_seconds, write_doc

NAME = "rl-peers"
DOC = "rl-peers.md"

#: The learning curves' checkpoints (trials), a geometric grid; each cell's stop at its budget, which is added.
GRID = (10, 25, 50, 100, 250, 500, 1000, 2500, 5000, 10000, 25000, 50000)
#: The peers' kicks an episode on the analytic backend and on PyBullet; episodes per cell.
BUDGET, PYBULLET_BUDGET, EPISODES = 50_000, 5_000, 2
#: The judging root seed: new, used by no other report, and it chose nothing. The tuning root seed.
SEED, TUNING_SEED = 3434, 3401
#: The error levels of the headline table (m): the paper's figure, and a tighter one.
LEVELS = (0.35, 0.15)
#: The tuning phase: Optuna trials per algorithm, kicks per trial, trials run side by side (one sweep).
TUNE_TRIALS, TUNE_BUDGET, TUNE_BATCH = 8, 5_000, 2
#: The regimen whose ``evaluation`` block every cell is evaluated with.
REFERENCE = "one-stage-gp.yaml"


@dataclass(frozen=True)
class Method:
    """One method: its shipped regimen; ``peer``: an RL/ES agent (budget set by the study)."""

    key: str
    label: str
    regimen: str
    peer: bool


METHODS = (
    Method("default", "default learner (GP forward model)", "one-stage-gp.yaml", False),
    Method("lwr", "LWR (the paper's learner)", "one-stage-improved.yaml", False),
    Method("sac", "SAC", "one-stage-sac.yaml", True),
    Method("td3", "TD3", "one-stage-td3.yaml", True),
    Method("ppo", "PPO", "one-stage-ppo.yaml", True),
    Method("cmaes", "CMA-ES (contextual, affine)", "one-stage-cmaes.yaml", True),
)
PEERS = tuple(m for m in METHODS if m.peer)


def describe() -> str:
    """One line: what the study measures, and what it costs at its defaults."""
    return summary_line(__doc__)


# ---------------------------------------------------------------------------
# cells
# ---------------------------------------------------------------------------

def _load(name: str, sets=()):
    from kickctl.regimen import load_regimen

    return load_regimen(shipped(name), list(sets))


def checkpoints(budget: int) -> tuple[int, ...]:
    """The grid's points below ``budget``, and ``budget``."""
    return tuple(t for t in GRID if t < budget) + (int(budget),)


def evaluation_overrides(backend: str | None) -> dict[str, tuple[tuple[str, str], ...]]:
    """Per method, the override that gives it the reference regimen's ``evaluation`` block (none where
    its resolved block is that one already)."""
    sets = [f"backend={backend}"] if backend else []
    ref = _load(REFERENCE, sets).evaluation.model_dump(mode="json")
    out = {}
    for m in METHODS:
        own = _load(m.regimen, sets).evaluation.model_dump(mode="json")
        out[m.key] = () if own == ref else (("evaluation", flow(ref)),)
    return out


def learner_override(m: Method, settings: dict | None) -> tuple[tuple[str, str], ...]:
    """The ``learner`` override of a peer's regimen with ``settings`` on top (none without settings)."""
    if not settings:
        return ()
    base = _load(m.regimen).learner.model_dump(mode="json", exclude_none=True)
    return (("learner", flow({**base, **settings})),)


def backend_cells(backend: str, budget: int, *, learner: dict[str, dict], forced: dict) -> tuple[list, list]:
    """The baselines' cells and the peers' cells on ``backend`` (peers at ``budget`` kicks, with
    ``learner[key]`` settings)."""
    base = [Cell(shipped(m.regimen), forced[m.key], m.key) for m in METHODS if not m.peer]
    peers = [Cell(shipped(m.regimen), forced[m.key] + (("budget", str(budget)),)
                  + learner_override(m, learner.get(m.key)), m.key) for m in PEERS]
    return base, peers


def _study(cells, *, seed: int, episodes: int, backend: str | None) -> Study:
    at = {}
    for c in cells:
        res = _load(c.regimen, [f"{k}={v}" for k, v in c.overrides])
        at[c.name] = checkpoints(res.budget)
    return Study(tuple(cells), seed=seed, episodes=episodes, backend=backend, checkpoints=at)


# ---------------------------------------------------------------------------
# reading the curves
# ---------------------------------------------------------------------------

def median_curve(run) -> list[dict]:
    """``[{"trials", "median", ...}]``: the median over episodes of the evaluation mean error at each
    checkpoint (:func:`kickctl.comparison.run_curves`: a checkpoint past an episode's last trial is its
    final model, drawn at the last trial)."""
    from kickctl.comparison import run_curves

    return [r for r in run_curves(run, "mean_error") if r["n"]]


def first_crossing(curve: list[dict], level: float) -> int | None:
    """The first checkpoint at which the median curve is at or below ``level`` (None: never)."""
    from kickctl.comparison import trials_to_level

    return trials_to_level(curve, level, metric="median")


def value_at(curve: list[dict], t: float) -> tuple[int, float] | None:
    """The median curve at its last checkpoint at or below ``t``: ``(checkpoint, value)``."""
    below = [r for r in curve if r["trials"] <= t]
    return (int(below[-1]["trials"]), float(below[-1]["median"])) if below else None


def method_result(m: Method, sweep: Path) -> dict:
    """One method's curve, crossings, final error, trials and training time, from its run in ``sweep``."""
    from kickctl.comparison import describe as stats
    from kickctl.runs import Run

    run = Run.open(Path(sweep) / m.key)
    curve = median_curve(run)
    summaries = [run.episode_summary(i) or {} for i in range(run.episodes())]
    trials = [s.get("trials_total") for s in summaries if s.get("trials_total") is not None]
    train = [float(s["wall_time"]) for s in summaries if s.get("wall_time") is not None]
    return {"method": m, "run": run, "curve": curve, "last": int(curve[-1]["trials"]) if curve else 0,
            "reach": {lv: first_crossing(curve, lv) for lv in LEVELS},
            "final": float(curve[-1]["median"]) if curve else None,
            "trials": stats(trials), "train_s": float(sum(train)), "kicks": int(sum(trials))}


def _reach_text(r: dict, level: float) -> str:
    t = r["reach"][level]
    return f"{t:,}" if t is not None else f"not reached within {r['last']:,}"


def ratio_line(results: list[dict], level: float) -> str:
    """The best peer's trials to ``level`` over the default learner's, whichever way it falls (a lower
    or upper bound where one of them never gets there)."""
    default = next(r for r in results if r["method"].key == "default")
    peers = [r for r in results if r["method"].peer]
    reached = [r for r in peers if r["reach"][level] is not None]
    d = default["reach"][level]
    if reached:
        best = min(reached, key=lambda r: r["reach"][level])
        p = best["reach"][level]
        if d is None:
            return (f"{best['method'].label} reaches {level:g} m in {p:,} trials; the default learner does not "
                    f"within its {default['last']:,}: the ratio is at most {p / default['last']:.3g} "
                    f"(an upper bound)")
        return (f"{best['method'].label}, the first peer to reach {level:g} m, needs {p:,} trials; the default "
                f"learner {d:,}: ratio {p / d:.3g}")
    most = max(r["last"] for r in peers) if peers else 0
    if d is None:
        return f"neither the default learner nor any peer reaches {level:g} m: no ratio"
    return (f"no peer reaches {level:g} m within {most:,} trials; the default learner does in {d:,}: the ratio "
            f"is more than {most / d:.3g} (a lower bound: the peers were stopped at their budget)")


def headline_rows(results: list[dict]) -> list[str]:
    """The headline table's rows (Markdown), one per method."""
    default = next(r for r in results if r["method"].key == "default")
    at = default["trials"].get("median")
    rows = []
    for r in results:
        v = value_at(r["curve"], at) if at is not None else None
        at_text = DASH if v is None else f"{fmt_value(v[1], 3)} (t = {v[0]:,})"
        rows.append(f"| {r['method'].label} | {_reach_text(r, LEVELS[0])} | {_reach_text(r, LEVELS[1])} | "
                    f"{fmt_value(r['final'], 3)} (t = {r['last']:,}) | {at_text} |")
    return rows


def curve_rows(results: list[dict]) -> tuple[list[int], list[str]]:
    """The curves as a table: every checkpoint any method has, a row per method."""
    ts = sorted({int(p["trials"]) for r in results for p in r["curve"]})
    rows = []
    for r in results:
        by_t = {int(p["trials"]): p["median"] for p in r["curve"]}
        rows.append(f"| {r['method'].label} | " + " | ".join(fmt_value(by_t.get(t), 3) for t in ts) + " |")
    return ts, rows


def cost_rows(results: list[dict]) -> list[str]:
    """Training time per method from its episodes' records (``wall_time``), in all and per kick. (A run's
    own ``end - start`` is not one: a sweep makes its cells' runs together, so a later cell's counts the
    earlier cells' time; the sweeps' wall time is given whole, :func:`sweep_minutes`.)"""
    rows = []
    for r in results:
        per = 1000 * r["train_s"] / r["kicks"] if r["kicks"] else float("nan")
        rows.append(f"| {r['method'].label} | {r['kicks']:,} | {r['train_s'] / 60:.3g} | {per:.3g} |")
    return rows


def sweep_minutes(paths) -> list[dict]:
    """Each sweep folder's wall time from its record, start to end (min; resumes and curves included)."""
    return [{"path": str(p), "minutes": fmt_value(wall_seconds(p) / 60, 3)} for p in sorted({str(p) for p in paths})]


# ---------------------------------------------------------------------------
# tuning (optional)
# ---------------------------------------------------------------------------

def _space(trial, m: Method) -> dict:
    """One Optuna trial's settings of peer ``m``."""
    if m.key == "cmaes":
        return {"sigma0": trial.suggest_float("sigma0", 0.03, 1.0, log=True),
                "popsize": trial.suggest_categorical("popsize", [6, 12, 24, 48])}
    return {"learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
            "batch_size": trial.suggest_categorical("batch_size", [32, 64, 128, 256, 512])}


def search_defaults(m: Method) -> dict:
    """The untuned settings, Optuna's first trial (CMA-ES: popsize 12, cma's default for 20 weights)."""
    from kickctl.learning.rl import SB3_DEFAULTS

    if m.key == "cmaes":
        return {"sigma0": _load(m.regimen).learner.sigma0, "popsize": 12}
    d = SB3_DEFAULTS[m.key]
    return {"learning_rate": d["learning_rate"], "batch_size": d["batch_size"]}


def score(curve: list[dict]) -> float:
    """A tuning trial's score: the mean over its checkpoints of log10 of the evaluation mean error."""
    return float(np.mean([math.log10(max(p["median"], 1e-9)) for p in curve]))


def tune_peer(m: Method, *, out: Path, jobs: int, log, seed: int, trials: int, budget: int, extra: dict,
         forced: dict) -> dict:
    """Peer ``m``'s Optuna search on root seed ``seed``: ``trials`` one-episode runs of ``budget`` kicks on
    the analytic backend, :data:`TUNE_BATCH` at a time (one sweep each, ``tune-<key>-NN``). Returns
    ``{"best": settings, "rows": [(settings, score, sweep)]}``."""
    import optuna

    from kickctl.runs import Run

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    search = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=seed))
    search.enqueue_trial(search_defaults(m))
    rows = []
    for k in range(math.ceil(trials / TUNE_BATCH)):
        batch = [search.ask() for _ in range(min(TUNE_BATCH, trials - k * TUNE_BATCH))]
        settings = [_space(t, m) for t in batch]
        cells = [Cell(shipped(m.regimen), forced[m.key] + (("budget", str(budget)),)
                      + learner_override(m, {**extra, **s}), f"{m.key}-{k * TUNE_BATCH + i:02d}")
                 for i, s in enumerate(settings)]
        name = f"tune-{m.key}-{k:02d}"
        res = run_study(_study(cells, seed=seed, episodes=1, backend="analytic"), out, name, jobs=jobs, log=log)
        log(f"tuning {m.key}: {res.how} {res.path}")
        for t, s, c in zip(batch, settings, cells):
            value = score(median_curve(Run.open(res.path / c.name)))
            search.tell(t, value)
            rows.append((s, value, res.path))
    best = min(rows, key=lambda r: r[1])[0]
    return {"best": best, "rows": rows}


# ---------------------------------------------------------------------------
# the study
# ---------------------------------------------------------------------------

def _settings_text(s: dict) -> str:
    return ", ".join(f"{k} {fmt_value(v, 3)}" for k, v in s.items())


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None, seed: int = SEED, episodes: int = EPISODES,
        budget: int = BUDGET, pybullet_budget: int = PYBULLET_BUDGET, pybullet: bool = True,
        learner_overrides: dict | None = None, tune: bool = False, tuning_seed: int = TUNING_SEED,
        tune_trials: int = TUNE_TRIALS, tune_budget: int = TUNE_BUDGET) -> Path:
    """Run (or resume, or reuse) the study's sweeps under ``out`` and write the report (default
    ``out/rl-peers.md``, its figures in ``img/rl-peers/`` beside it).

    Parameters
    ----------
    seed : int
        The judging root seed (every cell's).
    episodes : int
        Episodes of every cell (the same seeds in each).
    budget, pybullet_budget : int
        The peers' kicks an episode on the analytic backend and on PyBullet.
    pybullet : bool
        Run the PyBullet half.
    learner_overrides : dict or None
        Per peer key (``sac``, ``td3``, ``ppo``, ``cmaes``), learner fields set on its regimen's learner
        (``{sac: {net_arch: [8, 8]}}``; tuned settings go on top).
    tune, tuning_seed, tune_trials, tune_budget
        The optional tuning phase (module docstring).
    """
    if learner_overrides is not None and not (isinstance(learner_overrides, dict)
                                              and all(isinstance(v, dict) for v in learner_overrides.values())):
        raise UsageError(f"learner_overrides: expected a mapping of peer -> learner fields (got {learner_overrides!r})")
    learner_overrides = dict(learner_overrides or {})
    peer_keys = [m.key for m in PEERS]
    bad = sorted(set(learner_overrides) - set(peer_keys))
    if bad:
        raise UsageError(f"learner_overrides: no such peer {', '.join(bad)} (expected some of {', '.join(peer_keys)})")
    for key, value in (("episodes", episodes), ("budget", budget), ("pybullet_budget", pybullet_budget),
                       ("tune_trials", tune_trials), ("tune_budget", tune_budget)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise UsageError(f"{key}: expected a positive whole number (got {value!r})")
    if tune and tuning_seed == seed:
        raise UsageError(f"tuning_seed: must differ from the judging seed {seed}")
    if tune:
        try:
            import optuna  # noqa: F401
        except ImportError:
            raise UsageError("tune=true needs Optuna, the 'rl' extra of kickctl: pip install -e '.[rl]'") from None
    log = log or stderr_log()
    out = Path(out)
    doc = Path(doc) if doc is not None else out / DOC
    img = doc.parent / "img" / "rl-peers"

    tuning, learner = [], {k: dict(v) for k, v in learner_overrides.items()}
    if tune:
        forced = evaluation_overrides("analytic")
        for m in PEERS:
            t = tune_peer(m, out=out, jobs=jobs, log=log, seed=tuning_seed, trials=tune_trials, budget=tune_budget,
                     extra=learner_overrides.get(m.key, {}), forced=forced)
            learner[m.key] = {**learner.get(m.key, {}), **t["best"]}
            tuning.append({"label": m.label, "best": _settings_text(t["best"]),
                           "rows": [f"| {m.label} | {_settings_text(s)} | {v:.3f} |" for s, v, _ in t["rows"]]})

    backends = [("analytic", "analytic", budget)] + ([("pybullet", None, pybullet_budget)] if pybullet else [])
    sections, made, forced_any = [], [], []
    for label, backend, b in backends:
        forced = evaluation_overrides(backend)
        forced_any += [f"{m.label} ({label})" for m in METHODS if forced[m.key]]
        base, peers = backend_cells(label, b, learner=learner, forced=forced)
        paths = {}
        for name, cells in ((f"baselines-{label}", base), (f"peers-{label}" + ("-tuned" if tune else ""), peers)):
            res = run_study(_study(cells, seed=seed, episodes=episodes, backend=backend), out, name, jobs=jobs, log=log)
            log(f"{name}: {res.how} {res.path}")
            made.append(res)
            paths.update({c.name: res.path for c in cells})
        results = [method_result(m, paths[m.key]) for m in METHODS]
        ts, crows = curve_rows(results)
        figure = _figure(results, img / f"curves-{label}.png", f"rolling task, {label} backend")
        sections.append({"backend": "PyBullet" if label == "pybullet" else "analytic", "budget": b,
                         "headline": headline_rows(results), "ratio": [ratio_line(results, lv) for lv in LEVELS],
                         "default_trials": fmt_value(results[0]["trials"].get("median"), 3),
                         "curve_head": [f"{t:,}" for t in ts], "curves": crows, "cost": cost_rows(results),
                         "sweeps": sweep_minutes(paths.values()),
                         "figure": str(Path(figure).relative_to(doc.parent))})

    cmd = command(NAME, jobs=jobs, out=out, seed=seed if seed != SEED else None,
                  episodes=episodes if episodes != EPISODES else None, budget=budget if budget != BUDGET else None,
                  pybullet_budget=pybullet_budget if pybullet_budget != PYBULLET_BUDGET else None,
                  pybullet=None if pybullet else False, learner_overrides=learner_overrides or None,
                  tune=True if tune else None, tuning_seed=tuning_seed if tune and tuning_seed != TUNING_SEED else None,
                  tune_trials=tune_trials if tune and tune_trials != TUNE_TRIALS else None,
                  tune_budget=tune_budget if tune and tune_budget != TUNE_BUDGET else None)
    cut = []
    if episodes < EPISODES:
        cut.append(f"{episodes} episode(s) a cell instead of {EPISODES}")
    if budget < BUDGET:
        cut.append(f"the analytic peers stopped at {budget:,} kicks instead of {BUDGET:,}")
    if not pybullet:
        cut.append("no PyBullet half")
    elif pybullet_budget < PYBULLET_BUDGET:
        cut.append(f"the PyBullet peers stopped at {pybullet_budget:,} kicks instead of {PYBULLET_BUDGET:,}")
    if learner_overrides:
        cut.append("the peers' learners changed from the regimens' (`learner_overrides`: "
                   + "; ".join(f"{k}: `{flow(v)}`" for k, v in learner_overrides.items()) + ")")
    text = render(TEMPLATES / "rl-peers.md.j2", cmd=cmd, stamp=stamp(made), seed=seed, episodes=episodes,
                  tune=tune, tuning_seed=tuning_seed, tune_trials=tune_trials, tune_budget=tune_budget,
                  tuning=tuning, forced=", ".join(forced_any), reference=REFERENCE, levels=LEVELS, cut=cut,
                  grid=", ".join(f"{t:,}" for t in GRID), sections=sections, out=str(out),
                  peers=", ".join(f"`regimens/{m.regimen}`" for m in PEERS))
    return write_doc(text, doc, out, DOC)


def _figure(results: list[dict], path: Path, title: str) -> Path:
    """The methods' curves on one figure (:func:`kickctl.study.figures.curves`), the levels dashed."""
    from kickctl.study import ResultTable
    from kickctl.study.figures import curves

    path.parent.mkdir(parents=True, exist_ok=True)
    table = ResultTable.from_runs([r["run"].path for r in results])
    return curves(table, path, labels=[r["method"].label for r in results], title=title, levels=LEVELS)
