"""Decompositions found from data: probe the task, measure its sensitivities, write a staged regimen (one pipeline).

The paper's stages are made by hand; its section 5 proposes that the system
explore a small part of the control manifold and find the decomposition
itself by principal components. :func:`decompose` does that in three steps
(docs/decomposition.md explains the analysis with the numbers of our scene):

1. **Probe.** Run the regimen's first-stage demonstrations, then ``probes``
   trials (default :data:`PROBES_PER_DIMENSION` per dimension of the condition space) spread over the condition space: a Latin hypercube over the x0
   components and the goal components of the regimen's last stage (its
   conditions), each kicked with the memory's current estimate of h for that
   condition (locally weighted regression on everything run so far, the
   regimen's own LWR settings, LWR's defaults when it learns by another
   kind: :func:`analysis_params`) plus a Gaussian perturbation of
   :data:`PROBE_SCALE` of each h component's range, so that every h component
   varies independently of the conditions. Trials go through
   :meth:`kickctl.backends.contract.Backend.trial` like any trial, each with its
   own seeded noise generator.
2. **Measure.** From the same experiences, a forward local affine fit
   ``(x0, h) -> goal components`` at every feasible probe gives
   ``d xf / d h`` and ``d xf / d x0`` (the fit's ``gradient``, per full range
   of each input); an inverse fit ``(x0, goal) -> h`` at
   :data:`SPAN_QUERIES` random conditions gives the span of h the task
   needs (5th to 95th percentile of the estimates, as a fraction of each h
   component's range).
3. **Analyse.** The coupling matrix ``M[o, j]`` is how far (in units of the
   tolerance) h component ``j`` moves goal component ``o`` over the span the
   task needs of it (root mean square of the local slopes times the span);
   ``X[o, k]`` is how far x0 component ``k`` moves ``o`` over its range with
   h held; both carry standard errors from the spread of the same numbers on
   :data:`HALVES` random halves of the trials (a delete-half jackknife). The
   singular values of M are the independent directions the stages must
   control at that precision. A stage judged on an outcome cannot ignore an h
   component that moves it by :data:`COUPLING` (half a tolerance): such an
   entry links the two, and the connected groups of that graph are the stages,
   so outcomes joined by one h component learn together. Uncertain numbers err
   on the safe side: an h component is corrected only where its effect is
   shown (an entry above the threshold by :data:`CONFIDENCE` standard errors;
   a stage regressing a component that does nothing learns noise), and an entry
   links unless it is shown below the threshold (a hidden coupling breaks a
   split). Each stage corrects its group's h components, sees the x0 components
   that cannot be shown to move its outcomes by less than half a
   tolerance, and its tolerance is the regimen's, or twice its coupling error
   (what the h components the other stages correct move its outcomes by,
   summed in quadrature) if that is larger. Stages are ordered by their
   leading singular value, the strongest first; h components with no effect
   shown are corrected by no stage (held at the backend's nominal kick, so
   they move nothing).

:func:`write_regimen` writes the result as a regimen: every top-level field of
the input the probes ran under (task, backend and its options, goal, ranges,
seed, budget, evaluation, and any the schema gains; not its description,
stages or demonstrations), its last stage's learner and practice settings
(strategy, prowess, eta, mu, walk step, goal sampling, budgets), the stages of
the analysis, and the demonstrations and probes as the first stage's explicit
demonstrations (so they count in trials to learn), with the measured numbers
behind every choice as YAML comments.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from kickctl.backends.contract import Backend
from kickctl.learning.memory import Memory
from kickctl.learning.params import LWRParams
from kickctl.learning.stages import resolve_conditions
from kickctl.regimen.schema import Regimen
from kickctl.tasks import task_of
from kickctl.training.demonstrations import plan_demonstrations

__all__ = ["OUTCOMES", "PROBES_PER_DIMENSION", "default_probes", "PROBE_SCALE", "SPAN_QUERIES", "COUPLING", "TOLERANCE_MARGIN", "HALVES", "CONFIDENCE", "ProbeTrial",
           "Sensitivities", "StageChoice", "Analysis", "Decomposition", "run_probes", "measure", "analyse", "decompose",
           "write_regimen", "summary", "stage_line", "format_summary"]

#: the outcome components analysed: the goal-plane crossing, which evaluation judges (Task.goal_error)
OUTCOMES = ("y", "z")
#: probe trials by default per dimension of the condition space (x0 components and OUTCOMES), besides
#: the first stage's demonstrations: the usual n = 10 d of a first design for a computer experiment
#: (rolling: 4 dimensions, 40 probes; stand: 2, 20)
PROBES_PER_DIMENSION = 10
#: std of a probe's perturbation of each h component, as a fraction of its range
PROBE_SCALE = 0.05
#: random conditions at which the inverse fit gives the span of h the task needs
SPAN_QUERIES = 200
#: an outcome and an h (or x0) component are coupled when the one moves the other by this many tolerances
COUPLING = 0.5
#: a stage's tolerance is at least this many times its coupling error
TOLERANCE_MARGIN = 2.0
#: random halves of the trials whose spread gives the coupling numbers' standard errors (delete-half jackknife)
HALVES = 20
#: standard errors between a coupling number and the threshold before it counts as shown
CONFIDENCE = 2.0


@dataclass(frozen=True)
class ProbeTrial:
    """One executed trial of the probe phase."""

    kind: str                       # "demo" | "probe"
    x0: tuple[float, ...]
    h: tuple[float, ...]
    xf: tuple[float, ...] | None    # achieved full xf; None if infeasible
    target: tuple[float, ...] = ()  # the goal components a probe aimed at (empty for demonstrations)


@dataclass
class Sensitivities:
    """What the memory says about the task (docs/decomposition.md).

    ``grad_h`` (Q, |O|, |H|) and ``grad_x0`` (Q, |O|, |X|) are the forward
    fits' slopes at the Q feasible trials, in outcome units per full range of
    each input; ``h_span`` (|H|,) is the span of h the task needs, as a
    fraction of each component's range.
    """

    outcomes: tuple[str, ...]
    h_names: tuple[str, ...]
    x0_names: tuple[str, ...]
    grad_h: np.ndarray
    grad_x0: np.ndarray
    h_span: np.ndarray
    forward_rms: np.ndarray          # (|O|,) leave-one-out RMS error of the forward fits (outcome units)
    halves_h: np.ndarray | None = None   # (B, |O|, |H|) RMS slopes on random halves of the trials
    halves_x0: np.ndarray | None = None  # (B, |O|, |X|) likewise


@dataclass(frozen=True)
class StageChoice:
    """One stage of the written regimen and the numbers behind it."""

    outcomes: tuple[str, ...]
    h: tuple[str, ...]
    x0: tuple[str, ...]
    tolerance: float
    coupling_error: float           # outcome motion (units of the outcomes) by the other stages' h
    singular_value: float           # leading singular value of the stage's block of M


@dataclass
class Analysis:
    """What :func:`analyse` found (module docstring, step 3)."""

    tolerance: float                 # the unit of M and X: the regimen's tolerance on the goal components
    M: np.ndarray                    # (|O|, |H|) coupling, in tolerances
    M_se: np.ndarray                 # its standard errors (delete-half jackknife)
    X: np.ndarray                    # (|O|, |X|) x0 coupling, in tolerances
    X_se: np.ndarray                 # its standard errors
    singular_values: np.ndarray
    h_directions: np.ndarray         # (r, |H|) right singular vectors of M
    outcome_directions: np.ndarray   # (|O|, r) left singular vectors of M
    stages: list[StageChoice]
    dropped_h: tuple[str, ...]       # corrected by no stage


@dataclass
class Decomposition:
    """The result of :func:`decompose`."""

    regimen: Regimen
    trials: list[ProbeTrial]
    sensitivities: Sensitivities
    analysis: Analysis
    seconds: dict[str, float] = field(default_factory=dict)


# ---------------------------------------------------------------------------
# probe
# ---------------------------------------------------------------------------

def _latin_hypercube(n: int, d: int, rng: np.random.Generator) -> np.ndarray:
    """n points in [0, 1)^d, one in each of n equal slices of every axis."""
    cols = [(rng.permutation(n) + rng.random(n)) / n for _ in range(d)]
    return np.array(cols).T.reshape(n, d)


def _condition_box(regimen: Regimen) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper ends of the x0 components and :data:`OUTCOMES` as the regimen's last stage draws
    them (a component it does not set: the task's range)."""
    task = task_of(regimen)
    conds = resolve_conditions(regimen, task)[-1]
    names = task.x0_names + OUTCOMES
    lows = [conds[n].low if n in conds else task.component(n).low for n in names]
    highs = [conds[n].high if n in conds else task.component(n).high for n in names]
    return np.array(lows, float), np.array(highs, float)


def _streams(seed: int) -> list[np.random.SeedSequence]:
    """The four independent random streams of a decomposition: probe design, probe noise, span queries, halves."""
    return np.random.SeedSequence(seed).spawn(4)


def analysis_params(regimen: Regimen) -> LWRParams:
    """The local fits' settings of the probes' estimates and of the measurement: the regimen's last
    stage's LWR settings, or LWR's defaults when that stage learns by another kind (a GP learner is
    what the written regimen learns with, not how the analysis measures slopes)."""
    spec = regimen.learner_for(regimen.stages[-1])
    return spec.params() if spec.kind == "lwr" else LWRParams()


def default_probes(regimen: Regimen) -> int:
    """:data:`PROBES_PER_DIMENSION` times the dimension of the regimen's condition space."""
    return PROBES_PER_DIMENSION * (len(task_of(regimen).x0_names) + len(OUTCOMES))


def run_probes(regimen: Regimen, backend: Backend, probes: int | None = None, seed: int = 0) -> list[ProbeTrial]:
    """The first stage's demonstrations, then ``probes`` probe trials (default :func:`default_probes`;
    module docstring, step 1)."""
    probes = default_probes(regimen) if probes is None else probes
    if probes < 0:
        raise ValueError(f"probes must be >= 0 (got {probes})")
    task = task_of(regimen)
    hs = backend.h_space
    design_ss, noise_ss, _, _ = _streams(seed)
    rng = np.random.default_rng(design_ss)
    noise_words = [int(w) for w in noise_ss.generate_state(2)]
    o_idx = task.xf_index(OUTCOMES)
    mem = Memory(np.concatenate([task.x0_scale(), task.xf_scale()[o_idx]]), hs.dim)
    params = analysis_params(regimen)
    trials: list[ProbeTrial] = []

    def run(kind, x0, h, target=()):
        out = backend.trial(np.asarray(x0, float), np.asarray(h, float),
                            np.random.default_rng(noise_words + [len(trials)]))
        xf = np.asarray(out.xf, float)
        ok = bool(out.feasible) and bool(np.all(np.isfinite(xf[o_idx])))
        trials.append(ProbeTrial(kind, tuple(map(float, x0)), tuple(map(float, h)),
                                 tuple(map(float, xf)) if ok else None, tuple(map(float, target))))
        if ok:
            mem.add(np.concatenate([x0, xf[o_idx]]), h)

    for _stage, x0, h in plan_demonstrations(regimen, backend, np.random.SeedSequence(seed)):
        run("demo", x0, h)
    if len(mem) == 0:
        raise ValueError("no demonstration of the first stage was feasible: nothing to probe from")
    lows, highs = _condition_box(regimen)
    unit = _latin_hypercube(probes, len(lows), rng)
    span = hs.high - hs.low
    for j in range(probes):
        c = lows + unit[j] * (highs - lows)
        x0, target = c[: len(task.x0_names)], c[len(task.x0_names):]
        h_est, _ = mem.predict(np.concatenate([x0, target]), params)
        h = hs.clip(hs.clip(h_est) + PROBE_SCALE * span * rng.standard_normal(hs.dim))
        run("probe", x0, h, target)
    return trials


# ---------------------------------------------------------------------------
# measure
# ---------------------------------------------------------------------------

def _forward_slopes(trials: Sequence[ProbeTrial], o_idx, scale, params) -> tuple[np.ndarray, list[float]]:
    """Slopes (Q, |O|, |x0| + |H|) of the forward fit (x0, h) -> outcomes at each of ``trials`` (per full
    range of each input), and each fit's PRESS."""
    forward = Memory(scale, len(o_idx))
    for t in trials:
        forward.add(np.concatenate([t.x0, t.h]), np.asarray(t.xf)[o_idx])
    # slopes of the scene, not of its noise: the widest neighbourhood the learner allows, not PRESS's choice
    fparams = replace(params, neighbors=min(len(forward), params.max_neighbors), min_neighbors=None)
    grads, sq = [], []
    for t in trials:
        _, info = forward.predict(np.concatenate([t.x0, t.h]), fparams)
        grads.append(np.asarray(info["gradient"]).T)
        sq.append(info["press"] if math.isfinite(info["press"]) else np.nan)
    return np.array(grads), sq


def measure(regimen: Regimen, h_space, trials: Sequence[ProbeTrial], seed: int = 0) -> Sensitivities:
    """Forward slopes at every feasible trial and the span of h the task needs (module docstring, step 2)."""
    task = task_of(regimen)
    o_idx = task.xf_index(OUTCOMES)
    params = analysis_params(regimen)
    ok = [t for t in trials if t.xf is not None]
    if len(ok) < 3:
        raise ValueError(f"only {len(ok)} feasible trial(s): too few to measure sensitivities; "
                         "give more --probes")
    nx = len(task.x0_names)
    h_scale = np.asarray(h_space.high - h_space.low, float)
    inverse = Memory(np.concatenate([task.x0_scale(), task.xf_scale()[o_idx]]), h_space.dim)
    for t in ok:
        inverse.add(np.concatenate([t.x0, np.asarray(t.xf)[o_idx]]), t.h)
    scale = np.concatenate([task.x0_scale(), h_scale])
    grads, sq = _forward_slopes(ok, o_idx, scale, params)
    # delete-half jackknife: the slopes' RMS on random halves of the trials, for its standard error
    half_rng = np.random.default_rng(_streams(seed)[3])
    halves = []
    for _ in range(HALVES):
        pick = half_rng.permutation(len(ok))[: len(ok) // 2]
        g, _ = _forward_slopes([ok[i] for i in sorted(pick)], o_idx, scale, params)
        halves.append(np.sqrt(np.mean(g ** 2, axis=0)))
    halves = np.array(halves)
    lows, highs = _condition_box(regimen)
    rng = np.random.default_rng(_streams(seed)[2])
    queries = lows + _latin_hypercube(SPAN_QUERIES, len(lows), rng) * (highs - lows)
    est = np.array([h_space.clip(inverse.predict(q, params)[0]) for q in queries])
    lo, hi = np.percentile(est, [5, 95], axis=0)
    # PRESS is summed over the outputs: its root, shared out evenly, is each output's typical error
    rms = np.sqrt(np.nanmean(sq) / len(o_idx)) * np.ones(len(o_idx))
    return Sensitivities(OUTCOMES, tuple(h_space.names), task.x0_names, grads[:, :, nx:], grads[:, :, :nx],
                         (hi - lo) / h_scale, rms, halves[:, :, nx:], halves[:, :, :nx])


# ---------------------------------------------------------------------------
# analyse
# ---------------------------------------------------------------------------

def _groups(edges: np.ndarray) -> list[tuple[list[int], list[int]]]:
    """Connected components of the bipartite graph outcomes x h with the given edges (outcome lists sorted)."""
    n_o, n_h = edges.shape
    seen_o, out = set(), []
    for start in range(n_o):
        if start in seen_o:
            continue
        os_, hs_, todo = {start}, set(), [("o", start)]
        while todo:
            kind, i = todo.pop()
            if kind == "o":
                for j in np.flatnonzero(edges[i]):
                    if j not in hs_:
                        hs_.add(int(j))
                        todo.append(("h", int(j)))
            else:
                for o in np.flatnonzero(edges[:, i]):
                    if o not in os_:
                        os_.add(int(o))
                        todo.append(("o", int(o)))
        seen_o |= os_
        out.append((sorted(os_), sorted(hs_)))
    return out


def analyse(sens: Sensitivities, tolerance: float) -> Analysis:
    """Coupling matrices, their SVD and the stages (module docstring, step 3)."""
    if not tolerance > 0:
        raise ValueError(f"tolerance must be > 0 (got {tolerance})")
    n_o = len(sens.outcomes)
    M = np.sqrt(np.mean(sens.grad_h ** 2, axis=0)) * sens.h_span[None, :] / tolerance
    X = np.sqrt(np.mean(sens.grad_x0 ** 2, axis=0)) / tolerance if sens.grad_x0.shape[2] else np.zeros((n_o, 0))
    # delete-half jackknife standard errors (the spread of the halves' numbers); zero without halves
    M_se = np.std(sens.halves_h, axis=0) * sens.h_span[None, :] / tolerance \
        if sens.halves_h is not None else np.zeros_like(M)
    X_se = np.std(sens.halves_x0, axis=0) / tolerance \
        if sens.halves_x0 is not None and X.shape[1] else np.zeros_like(X)
    U, S, Vt = np.linalg.svd(M, full_matrices=False)
    # an h component is corrected only where its effect is shown (above the threshold by CONFIDENCE
    # standard errors); among those, outcomes are kept together unless their separation is shown
    kept = np.any(M - CONFIDENCE * M_se >= COUPLING, axis=0)
    edges = (M + CONFIDENCE * M_se >= COUPLING) & kept[None, :]
    stages = []
    used: set[int] = set()
    for os_, hs_ in _groups(edges):
        used |= set(hs_)
        # what varies while this stage is frozen or learning: the h the other stages correct (an h component
        # no stage corrects stays at the nominal kick and moves nothing)
        others = [j for j in np.flatnonzero(kept) if j not in hs_]
        coupling = float(np.max(np.sqrt(np.sum(M[np.ix_(os_, others)] ** 2, axis=1)))) * tolerance if others else 0.0
        block = M[np.ix_(os_, hs_)] if hs_ else np.zeros((len(os_), 1))
        sv = float(np.linalg.svd(block, compute_uv=False)[0])
        x0 = tuple(sens.x0_names[k] for k in range(X.shape[1])
                   if np.any(X[os_, k] + CONFIDENCE * X_se[os_, k] >= COUPLING))
        tol = max(tolerance, TOLERANCE_MARGIN * coupling)
        stages.append(StageChoice(tuple(sens.outcomes[o] for o in os_), tuple(sens.h_names[j] for j in hs_), x0,
                                  tol, coupling, sv))
    stages.sort(key=lambda s: -s.singular_value)
    dropped = tuple(n for j, n in enumerate(sens.h_names) if j not in used)
    return Analysis(tolerance, M, M_se, X, X_se, S, Vt, U, stages, dropped)


def decompose(regimen: Regimen, backend: Backend, probes: int | None = None, seed: int = 0) -> Decomposition:
    """Probe, measure and analyse (module docstring); :func:`write_regimen` writes the result."""
    t0 = time.perf_counter()
    trials = run_probes(regimen, backend, probes, seed)
    t1 = time.perf_counter()
    sens = measure(regimen, backend.h_space, trials, seed)
    analysis = analyse(sens, float(regimen.stages[-1].tolerance))
    t2 = time.perf_counter()
    return Decomposition(regimen, trials, sens, analysis, {"probes": t1 - t0, "analysis": t2 - t1})


# ---------------------------------------------------------------------------
# write
# ---------------------------------------------------------------------------

def _num(v: float) -> str:
    return repr(float(v))


def _table(rows: Sequence[Sequence[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))) for r in rows]


def _condition_yaml(task, name: str, cond) -> str:
    if cond.demonstrated:
        return "demonstrated"
    c = task.component(name)
    if (cond.low, cond.high) == (c.low, c.high):
        return "range"
    return _num(cond.low) if cond.fixed else f"[{_num(cond.low)}, {_num(cond.high)}]"


def write_regimen(dec: Decomposition, *, source: str = "", command: str = "") -> str:
    """The decomposition as regimen YAML, its measured numbers as comments (module docstring)."""
    import yaml

    reg, sens, an = dec.regimen, dec.sensitivities, dec.analysis
    task = task_of(reg)
    last = reg.stages[-1]
    n_demo = sum(t.kind == "demo" for t in dec.trials)
    n_probe = len(dec.trials) - n_demo
    feasible = sum(t.xf is not None for t in dec.trials)
    tol = an.tolerance
    c = ["Written by kickctl decompose" + (f" from {source}" if source else "") + ".",
         *( [f"Command: {command}"] if command else []),
         f"Probes: the first stage's {n_demo} demonstration(s) and {n_probe} probe trial(s) "
         f"({feasible} feasible), listed below as the first stage's demonstrations.",
         f"Unit of the coupling numbers: the regimen's tolerance on {', '.join(sens.outcomes)} ({tol:g}).",
         "",
         "Span of h the task needs (5th-95th percentile of the inverse fit over "
         f"{SPAN_QUERIES} random conditions, fraction of each range):",
         "  " + ", ".join(f"{n} {s:.2f}" for n, s in zip(sens.h_names, sens.h_span)),
         "Coupling M[o, j]: how far h component j moves outcome o over that span (RMS of the forward fits'",
         f"slopes at {sens.grad_h.shape[0]} feasible trials times the span), in tolerances:"]
    rows = [["", *sens.h_names]] + [[o, *(f"{v:.2f}±{e:.2f}" for v, e in zip(an.M[i], an.M_se[i]))]
                                    for i, o in enumerate(sens.outcomes)]
    c += ["  " + line for line in _table(rows)]
    if an.X.shape[1]:
        c.append("x0 coupling X[o, k]: how far x0 component k moves outcome o over its range, h held, in tolerances:")
        rows = [["", *sens.x0_names]] + [[o, *(f"{v:.2f}±{e:.2f}" for v, e in zip(an.X[i], an.X_se[i]))]
                                         for i, o in enumerate(sens.outcomes)]
        c += ["  " + line for line in _table(rows)]
    c.append("Singular values of M (independent directions to control, in tolerances): "
             + ", ".join(f"{s:.2f}" for s in an.singular_values))
    for i, s in enumerate(an.singular_values):
        c.append(f"  direction {i + 1} ({s:.2f}): h " + ", ".join(
            f"{n} {v:+.2f}" for n, v in zip(sens.h_names, an.h_directions[i])) + "; outcomes " + ", ".join(
            f"{o} {v:+.2f}" for o, v in zip(sens.outcomes, an.outcome_directions[:, i])))
    c.append(f"(± a standard error from {HALVES} random halves of the trials.) An h component is corrected when "
             f"some entry is >= {COUPLING:g} by {CONFIDENCE:g} standard")
    c.append(f"errors; an entry that cannot be shown below {COUPLING:g} (entry + {CONFIDENCE:g} s.e.) couples its outcome "
             "to it; connected groups are the stages; x0 is seen likewise.")
    if an.dropped_h:
        c.append(f"Corrected by no stage (no effect of {COUPLING:g} tolerance shown): {', '.join(an.dropped_h)} "
                 "(held at the backend's nominal kick).")
    if len(an.stages) == 1:
        c.append("Result: ONE stage. Every outcome is coupled to the others through an h component, so a split "
                 "could leave a coupling error of half a tolerance or more unseen; fewer, wider stages it is.")
    else:
        c.append(f"Result: {len(an.stages)} stages, ordered by their leading singular value (strongest first).")
    c.append("Forward fits' leave-one-out RMS error: "
             + ", ".join(f"{o} {v:.3g}" for o, v in zip(sens.outcomes, sens.forward_rms)))
    c.append("Practice settings (strategy, prowess, eta, mu, walk step, goal sampling, budgets) are the source's "
             "last stage's.")
    out = ["# " + line if line else "#" for line in c]
    # Every top-level field of the source as the probes ran under it (task, backend and its options, goal,
    # ranges, seed, budget, evaluation, and any field the schema gains), but for those written anew here:
    # the description, the learner (the last stage's), the demonstrations (the probes, in the first stage).
    fields = reg.model_dump(mode="json", exclude_none=True)
    fields.update(description=f"Stages found by kickctl decompose from {source or 'a regimen'}: "
                  + "; ".join(f"{'+'.join(s.outcomes)} by {', '.join(s.h)}" for s in an.stages) + ".",
                  learner=reg.learner_for(last).model_dump(mode="json"))
    fields.pop("demonstrations", None)
    names = list(fields)
    before, after = names[:names.index("stages")], names[names.index("stages") + 1:]
    out.append(yaml.safe_dump({n: fields[n] for n in before}, sort_keys=False, default_flow_style=None,
                              width=100).rstrip())
    out.append("stages:")
    conds = resolve_conditions(reg, task)[-1]
    practice = last.model_dump(include={"prowess", "strategy", "eta", "mu", "walk_step", "goal_sampling",
                                        "goal_budget", "stage_budget", "delta", "repeats"}, exclude_none=True)
    for i, s in enumerate(an.stages):
        others = [n for st in an.stages if st is not s for n in st.h]
        out.append(f"  # stage {i + 1}: outcomes {', '.join(s.outcomes)}; leading singular value "
                   f"{s.singular_value:.2f}; the other stages' h ({', '.join(others) or 'none'}) move them by "
                   f"{s.coupling_error:.3g} (tolerance {s.tolerance:g} = max({tol:g}, {TOLERANCE_MARGIN:g} x that)); "
                   f"sees x0 {', '.join(s.x0) or 'none'}" + (f" (x0 coupling not shown below {COUPLING:g})" if s.x0 else ""))
        out.append(f"  - name: {'-'.join(s.outcomes)}")
        out.append(f"    x0: [{', '.join(s.x0)}]")
        out.append(f"    xf: [{', '.join(s.outcomes)}]")
        out.append(f"    h: [{', '.join(s.h)}]")
        names = (task.x0_names if i == 0 else ()) + s.outcomes
        out.append("    conditions: {" + ", ".join(f"{n}: {_condition_yaml(task, n, conds[n])}" for n in names) + "}")
        out.append(f"    tolerance: {_num(round(s.tolerance, 4))}")
        for key, value in practice.items():
            out.append(f"    {key}: {value}")
        if i == 0:
            out.append("    demonstrations:")
            for j, t in enumerate(dec.trials):
                what = f"probe {j - n_demo + 1}" if t.kind == "probe" else f"demonstration {j + 1}"
                got = ("infeasible" if t.xf is None else
                       ", ".join(f"{o} {t.xf[task.xf_names.index(o)]:.3f}" for o in sens.outcomes))
                out.append(f"      - {{x0: [{', '.join(map(_num, t.x0))}], h: [{', '.join(map(_num, t.h))}]}}"
                           f"  # {what}: {got}")
    out.append(yaml.safe_dump({n: fields[n] for n in after}, sort_keys=False, default_flow_style=None,
                              width=100).rstrip())
    return "\n".join(out) + "\n"


def summary(dec: Decomposition) -> dict:
    """The analysis as plain data (what ``kickctl decompose --json`` prints)."""
    sens, an = dec.sensitivities, dec.analysis
    return {
        "probes": sum(t.kind == "probe" for t in dec.trials),
        "demonstrations": sum(t.kind == "demo" for t in dec.trials),
        "feasible": sum(t.xf is not None for t in dec.trials),
        "seconds": dict(dec.seconds),
        "tolerance": an.tolerance,
        "outcomes": list(sens.outcomes), "h": list(sens.h_names), "x0": list(sens.x0_names),
        "h_span": sens.h_span.tolist(),
        "coupling": an.M.tolist(), "x0_coupling": an.X.tolist(),
        "coupling_se": an.M_se.tolist(), "x0_coupling_se": an.X_se.tolist(),
        "singular_values": an.singular_values.tolist(),
        "stages": [{"outcomes": list(s.outcomes), "h": list(s.h), "x0": list(s.x0), "tolerance": s.tolerance,
                    "coupling_error": s.coupling_error, "singular_value": s.singular_value} for s in an.stages],
        "dropped_h": list(an.dropped_h),
    }


def stage_line(st: dict) -> str:
    """One stage of :func:`summary` in words."""
    return (f"{'+'.join(st['outcomes'])} by {', '.join(st['h'])}; sees x0 {', '.join(st['x0']) or 'none'}; "
            f"tolerance {st['tolerance']:g} (coupling error {st['coupling_error']:.3g})")


def format_summary(summ: dict) -> list[str]:
    """A few lines of :func:`summary` for a terminal."""
    lines = [f"probes: {summ['demonstrations']} demonstration(s) + {summ['probes']} probe(s), "
             f"{summ['feasible']} feasible, {summ['seconds'].get('probes', 0):.1f} s; analysis "
             f"{summ['seconds'].get('analysis', 0):.1f} s",
             "singular values (tolerances): " + ", ".join(f"{v:.2f}" for v in summ["singular_values"])]
    for i, st in enumerate(summ["stages"]):
        lines.append(f"stage {i + 1}: {stage_line(st)}")
    if summ["dropped_h"]:
        lines.append(f"corrected by no stage: {', '.join(summ['dropped_h'])}")
    return lines
