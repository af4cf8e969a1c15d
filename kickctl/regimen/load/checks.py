"""Semantic checks of a valid regimen: against its task, and against the backend that will run it.

:func:`_semantic_issues` checks what pydantic cannot see (component names of
the task, ranges, conditions, tolerances against the extent of a stage's xf
space, C-REPS batches, demonstrations, evaluation points), each issue at the
line that asks for it; :func:`check_against_backend` checks what needs the
backend (the goal against :attr:`Backend.reach
<kickctl.backends.contract.Backend.reach>`, h components, demonstration lengths).
"""

from __future__ import annotations

import difflib
import math
from typing import TYPE_CHECKING

from kickctl.regimen.load.source import RegimenError, RegimenIssue, _find, _Node
from kickctl.regimen.schema import BackendDemos, ConditionValue, CREPSSpec, GPREPSSpec, PerturbDemos, Regimen

if TYPE_CHECKING:
    from kickctl.regimen.load import ResolvedRegimen

def _task_issues(reg: Regimen, add) -> bool:
    """Check the regimen's ``ranges`` and ``goal`` against its task; True if they fit it."""
    from kickctl.tasks import get_task

    task = get_task(reg.task)
    ok = True
    for n, (lo, hi) in reg.ranges.items():
        path = ("ranges", n)
        if n not in task.x0_names:
            close = difflib.get_close_matches(n, task.x0_names, n=1)
            hint = (f"; did you mean {close[0]!r}?" if close else
                    "; y and z follow the goal's width and height (goal: {width, height})" if n in ("y", "z") else "")
            add(path, f"task {task.name!r} has no x0 component {n!r} to narrow "
                      f"(its x0 components: {', '.join(task.x0_names) or 'none'}){hint}", key=True)
            ok = False
            continue
        try:
            task.with_ranges({n: (lo, hi)})
        except ValueError as e:
            add(path, str(e).partition(": ")[2])
            ok = False
    if reg.goal is not None and reg.goal.distance is not None and "distance" in task.x0_names:
        c = task.component("distance")
        add(("goal", "distance"), f"task {task.name!r} draws its goal distance per goal (x0 component 'distance', "
                                  f"{c.low:g}-{c.high:g} m); narrow it with ranges: {{distance: [low, high]}}")
        ok = False
    return ok


def _semantic_issues(reg: Regimen, tree: _Node) -> list[RegimenIssue]:
    from kickctl.tasks import get_task, task_of

    issues: list[RegimenIssue] = []

    def add(path: tuple, msg: str, key: bool = False):
        node = _find(tree, path)
        src = (node.key_source if key and node.key_source else node.source)
        issues.append(RegimenIssue(src, path, msg))

    # the checks below are against the task as the regimen changes it (or as it is, if those changes are wrong)
    task = task_of(reg) if _task_issues(reg, add) else get_task(reg.task)

    x0_names, xf_names = task.x0_names, task.xf_names
    all_names = x0_names + xf_names

    def names(kind: str) -> str:
        got = x0_names if kind == "x0" else xf_names
        return ", ".join(got) if got else "none"

    settings: dict[str, ConditionValue] = {}
    stage_names: dict[str, int] = {}
    for si, st in enumerate(reg.stages):
        base = ("stages", si)
        if st.name in stage_names:
            add(base + ("name",), f"stage name {st.name!r} is already used by stages[{stage_names[st.name]}]")
        stage_names.setdefault(st.name, si)
        for kind, given, allowed in (("x0", st.x0, x0_names), ("xf", st.xf, xf_names)):
            for j, n in enumerate(given):
                if n not in allowed:
                    close = difflib.get_close_matches(n, allowed, n=1)
                    hint = f"; did you mean {close[0]!r}?" if close else ""
                    add(base + (kind, j), f"task {task.name!r} has no {kind} component {n!r} "
                                          f"(its {kind} components: {names(kind)}){hint}")
                elif n in given[:j]:
                    add(base + (kind, j), f"component {n!r} is listed twice")
        for n, v in st.conditions.items():
            p = base + ("conditions", n)
            if n not in all_names:
                close = difflib.get_close_matches(n, all_names, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                add(p, f"task {task.name!r} has no condition component {n!r} "
                       f"(it has {', '.join(all_names)}){hint}", key=True)
                continue
            c = task.component(n)
            if isinstance(v, tuple):
                lo, hi = v
                if not (math.isfinite(lo) and math.isfinite(hi)):
                    add(p, f"interval bounds must be finite (got [{lo}, {hi}])")
                elif not (c.contains(lo) and c.contains(hi)):
                    add(p, f"interval must lie inside {n}'s range [{c.low:g}, {c.high:g}] {c.unit} (got [{lo:g}, {hi:g}])")
            elif v == "demonstrated":
                if n not in xf_names:
                    add(p, f"'demonstrated' fixes an xf component at the demonstrations' mean outcome; "
                           f"{n!r} is an x0 component (give a number, [low, high] or range)")
            elif isinstance(v, float):
                if not math.isfinite(v) or not c.contains(v):
                    add(p, f"must lie inside {n}'s range [{c.low:g}, {c.high:g}] {c.unit} (got {v:g})")
            settings[n] = v
        if si == 0:
            missing = [n for n in x0_names if n not in st.conditions]
            if missing:
                add(base + ("conditions",) if "conditions" in _find(tree, base).value else base,
                    f"the first stage must set every x0 component; missing: {', '.join(missing)} "
                    f"(give a number, [low, high] or range)")
        for j, n in enumerate(st.xf):
            if n in xf_names and n not in settings:
                add(base + ("xf", j), f"stage sees xf component {n!r} but neither it nor an earlier stage "
                                      f"sets it in conditions (give a number, [low, high] or range)")
        # A tolerance as large as the whole seen space makes every kick a success.
        seen_xf = [task.component(n) for n in st.xf if n in xf_names]
        if seen_xf:
            diag = math.sqrt(sum(c.span ** 2 for c in seen_xf))
            units = sorted({c.unit for c in seen_xf})
            if len(units) > 1:
                add(base + ("xf",), f"a stage's xf components must share one unit for its tolerance "
                                    f"(got {', '.join(f'{c.name} [{c.unit}]' for c in seen_xf)})")
            elif st.tolerance >= diag:
                add(base + ("tolerance",), f"must be smaller than the extent of the stage's xf space "
                                           f"({diag:.3g} {units[0]}), else every kick succeeds (got {st.tolerance:g})")
        if st.learner is not None:
            try:
                reg.learner_for(st).check()
            except ValueError as e:  # each is valid alone, not merged with the regimen's learner
                add(base + ("learner",), f"{e} (with the regimen's learner settings)")
        if st.stop.kind == "predicted-error" and st.strategy not in ("creps", "gpreps"):
            kind = reg.learner_for(st).kind
            if kind != "gp-forward":
                add(base + ("stop", "kind"),
                    f"stop 'predicted-error' needs a learner that predicts outcomes, kind 'gp-forward' (this "
                    f"stage's learner is {kind!r}, whose predicted error is not in outcome units); use "
                    f"stop: {{kind: prowess}} or learner: {{kind: gp-forward}}")
            cal = st.stop.calibrate
            if cal is not None and math.ceil((cal.kicks + 1) * cal.level - 1e-12) > cal.kicks:
                add(base + ("stop", "calibrate", "kicks"),
                    f"{cal.kicks} kicks are too few for a conformal quantile at level {cal.level:g}: it needs "
                    f"at least {math.ceil(cal.level / (1 - cal.level) - 1e-12)}, else the stage never stops")
        if st.strategy in ("creps", "gpreps"):
            from kickctl.learning.features import n_terms

            opts = getattr(st, st.strategy) or (CREPSSpec() if st.strategy == "creps" else GPREPSSpec())
            field, what = ("batch", "a batch of {n} rollouts is") if st.strategy == "creps" else \
                ("samples", "{n} artificial samples per update are")
            d = len(st.x0) + len(st.xf)
            need = n_terms(d, 2 if opts.value_features == "quadratic" else 1)
            if getattr(opts, field) <= need:
                given = getattr(st, st.strategy) is not None and field in opts.model_fields_set
                add(base + ((st.strategy, field) if given else ("strategy",)),
                    f"{what.format(n=getattr(opts, field))} too small for a {opts.value_features} value baseline "
                    f"over the stage's {d}-D input: it needs more than {need}" + (" rollouts" if field == "batch" else ""))
        demos = reg.demonstrations_for(si)
        dpath = base + ("demonstrations",) if st.demonstrations is not None else ("demonstrations",)
        if si > 0 and isinstance(demos, BackendDemos):
            add(dpath + ("source",), "the backend's demonstrations are absolute kicks; a later stage learns "
                                     "corrections, so give it {perturb: N, scale: S} or an explicit list")
        if isinstance(demos, list):
            for j, d in enumerate(demos):
                if len(d.x0) != len(x0_names):
                    add(dpath + (j, "x0") if "x0" in _find(tree, dpath + (j,)).value else dpath + (j,),
                        f"x0 must have {len(x0_names)} component(s) ({names('x0')}) for task {task.name!r} "
                        f"(got {len(d.x0)})")
                else:
                    for k, (n, val) in enumerate(zip(x0_names, d.x0)):
                        c = task.component(n)
                        if not c.contains(val):
                            why = (f", the range ranges.{n} narrows it to: the world presents no other initial "
                                   f"conditions" if n in reg.ranges else "")
                            add(dpath + (j, "x0", k),
                                f"{n} must lie inside [{c.low:g}, {c.high:g}] {c.unit}{why} (got {val:g})")
    ev = reg.evaluation
    if ev.mode == "points":
        if not ev.points:
            add(("evaluation", "mode"), "mode 'points' needs a non-empty evaluation.points list of [y, z]")
        for j, (y, z) in enumerate(ev.points):
            if not task.goal.contains(y, z):
                add(("evaluation", "points", j), f"point must lie inside the goal mouth |y| <= {task.goal.width / 2:g}, "
                                                 f"0 <= z <= {task.goal.height:g} m (got [{y:g}, {z:g}])")
    if ev.margin * 2 >= min(task.goal.width, task.goal.height):
        add(("evaluation", "margin"), f"margin leaves no goal mouth (goal is {task.goal.width:g} m x {task.goal.height:g} m; got {ev.margin:g})")
    return issues


def _reach_issues(resolved: ResolvedRegimen, backend) -> list[RegimenIssue]:
    """The regimen's goal against what the backend can reach, each at the line that asks for it."""
    from kickctl.tasks import task_of

    reg = resolved.regimen
    task = task_of(reg)
    where = f"the {backend.name} backend's {task.scene} scene supports"
    issues = []
    for name, msg in backend.reach.problems(task).items():
        if name == "distance" and task.draws_goal:
            path = ("ranges", "distance") if "distance" in reg.ranges else ("task",)
        else:
            path = ("goal", name)
        issues.append(RegimenIssue(resolved.source_of(path), path, f"{where} {msg}"))
    return issues


def check_against_backend(resolved: ResolvedRegimen, backend) -> None:
    """Checks that need the backend: the goal against what the backend can reach
    (:attr:`Backend.reach <kickctl.backends.contract.Backend.reach>`), narrowed ranges that leave
    the first stage none of the backend's demonstrations, the h components a
    stage names, lengths of explicit demonstrations' ``h``, names in a per-component
    perturbation ``scale``. Raises :class:`RegimenError`."""
    reg = resolved.regimen
    hs = backend.h_space
    issues = _reach_issues(resolved, backend)
    first = reg.demonstrations_for(0)
    if reg.ranges and (first is None or isinstance(first, BackendDemos)) and not backend.demonstrations():
        issues.append(RegimenIssue(resolved.source_of(("ranges",)), ("ranges",),
                                   f"no demonstration of the {backend.name} backend lies inside these ranges (its "
                                   f"working kicks are for the task's own ranges); give the first stage "
                                   f"demonstrations: {{perturb: N}} (around the nominal kick, drawn from the stage's "
                                   f"conditions) or a list of {{x0, h}} inside them"))
    for si, st in enumerate(reg.stages):
        for j, n in enumerate(getattr(st, "h", ()) or ()):
            path = ("stages", si, "h", j)
            if n not in hs.names:
                close = difflib.get_close_matches(n, hs.names, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                issues.append(RegimenIssue(resolved.source_of(path), path,
                                           f"the {backend.name} backend has no h component {n!r} "
                                           f"(it has {', '.join(hs.names)}){hint}"))
            elif n in st.h[:j]:
                issues.append(RegimenIssue(resolved.source_of(path), path, f"h component {n!r} is listed twice"))
        demos = reg.demonstrations_for(si)
        dpath = ("stages", si, "demonstrations") if st.demonstrations is not None else ("demonstrations",)
        if isinstance(demos, list):
            for j, d in enumerate(demos):
                if len(d.h) != hs.dim:
                    issues.append(RegimenIssue(resolved.source_of(dpath + (j, "h")), dpath + (j, "h"),
                                               f"h must have {hs.dim} component(s) ({', '.join(hs.names)}) for the "
                                               f"{backend.name} backend (got {len(d.h)})"))
        elif isinstance(demos, PerturbDemos) and isinstance(demos.scale, dict):
            for n in demos.scale:
                if n not in hs.names:
                    issues.append(RegimenIssue(resolved.source_of(dpath + ("scale", n)), dpath + ("scale", n),
                                               f"the {backend.name} backend has no h component {n!r} "
                                               f"(it has {', '.join(hs.names)})"))
    if issues:
        raise RegimenError(issues)
