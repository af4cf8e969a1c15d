"""Trial records: the one format of a run's trial log, and its replay comparator (field by field of that format).

A :class:`TrialRecord` is one executed trial as ``episodes/NNN/trials.jsonl``
holds it, one JSON object a line. This module is the only place that turns a
line into a record and a record into a line (:meth:`TrialRecord.from_json`,
:meth:`TrialRecord.line`); resume, evaluation, anytime curves, Ray retries,
plots, compare and the benchmarks all read records through it (via
:func:`kickctl.runs.read_trials`).

Versions
--------
:data:`TRIAL_RECORD_VERSION` is recorded in ``run.json`` as
``trial_record_version``. Version 1 is the format every run has written so far
(runs without the key are version 1); a later version adds a reader here and
keeps this one. A log may also hold lines that are not trials: a goal found
unreachable (:class:`UnreachableGoal`, ``"event": "unreachable"``), which
:func:`as_records` and :func:`kickctl.runs.read_trials` pass over.
Version 2 adds ``model``: on the record of a trial after which a learner refitted its
hyper-parameters, the fitted state, ``[{"stage": i, "n": data size, "theta": [log hyper-parameters
per GP]}]`` (absent on the others). A version-1 log reads as version 2 without it, and a model rebuilt
from it optimises its hyper-parameters again, as it always did.

The model kept with the log
---------------------------
A model rebuilt from a log's records (evaluation, anytime curves, reports, resume and replay) takes
each logged refit's hyper-parameters instead of optimising them
(:meth:`kickctl.learning.stages.StageStack.keep`), so the model after t trials is the live one's, bit
for bit on the machine that logged it, and on another machine the same kernels: the logged
hyper-parameters are authoritative as the logged trials are. A replay can re-derive each of them and
check it within :data:`REPLAY_TOLERANCE` (of 1, log hyper-parameters being dimensionless) when asked
(:class:`ReplayComparator`'s ``models``); the logged one is used either way.

Replaying a log
---------------
A log is replayed when a run resumes, when a Ray task is retried, and by the
golden tests. The episode re-derives every trial from the logged prefix and
:class:`ReplayComparator` checks it against the logged one:

* discrete decisions must be equal: the trial number, stage, kind, goal,
  success, feasibility, reason, noise seed and the loop's discrete bookkeeping
  (``walk``'s phases and counters);
* continuous values must agree within :data:`REPLAY_TOLERANCE` of each
  component's declared range: ``x0`` against the task's x0 ranges, targets,
  outcomes and aims against the task's xf ranges, ``h`` and ``h_stage`` against
  the parameter space's; the walk's normalised points and distances against 1;
  the error against the widest xf range;

and once they agree **the logged values are used**: the episode goes on from
exactly what was logged, so a resumed episode continues the log, on whatever
machine resumes it. A real mismatch raises :class:`ReplayMismatch` naming the
trial, the field and both values.

Why that tolerance
------------------
Another CPU (other BLAS kernels, other SIMD code in numpy, another libm) gives
results that differ in the last bits. Free-running, such a difference grows
through the learning loop to 1e-4 .. 0.25 relative in ``h`` within tens of
trials, so a free-running episode is only ever compared on one machine. Replayed
from the log, each trial is re-derived from identical inputs and the difference
stays at what one trial's computation adds. ``python benchmarks/bench_replay.py``
measures it over every golden case (all backends, the LWR learner, every loop,
staged and one-stage, priors) under three other BLAS/SIMD settings: at most
1.7e-11 of the range in ``h`` (an ill-conditioned local fit amplifies the last
bit), 1e-14 in the aims, 6e-15 in outcomes run again. :data:`REPLAY_TOLERANCE`
= 1e-6 of the range is five orders above that and leaves room for solvers whose
stopping point moves with rounding (an optimiser's last iteration). It is far
below anything that matters physically or that a real change produces: the
finest joint resolution of the KUKA LBR4+ is about 1e-4 rad over a range of
about 4 rad (2.5e-5 of it); a kick moved by 1e-4 of its range, as the tests
move one, is refused; a different regimen, seed or version changes trials by
1e-3 .. 1 of a range.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from kickctl.backends.contract import TrialOutcome
from kickctl.io import jsonable

__all__ = ["TRIAL_RECORD_VERSION", "READ_VERSIONS", "REPLAY_TOLERANCE", "TrialRecord", "ReplayComparator",
           "ReplayMismatch", "record_floats", "compact_outcome", "dumps_line", "as_records", "as_logged", "read_back",
           "UnreachableGoal", "UNREACHABLE_REASONS", "log_entry", "as_log"]

#: the format of the trial records this version writes (``run.json``: ``trial_record_version``)
TRIAL_RECORD_VERSION = 2

#: the formats :meth:`TrialRecord.from_json` reads
READ_VERSIONS = (1, 2)

#: how far a re-derived continuous value may be from the logged one, as a fraction of its
#: component's declared range (see the module docstring for why)
REPLAY_TOLERANCE = 1e-6

#: keys of an outcome's ``info`` that belong to one session, not to the trial (the hardware
#: client's trial id): left out when outcomes are compared
SESSION_KEYS = ("trial_id",)


class ReplayMismatch(RuntimeError):
    """A logged trial is not the one the episode, re-derived from the logged prefix, would run."""

    def __init__(self, trial: int, field_: str, logged: Any, derived: Any, why: str = ""):
        self.trial, self.field, self.logged, self.derived = trial, field_, logged, derived
        super().__init__(f"logged trial {trial}: {field_} is {_short(logged)} in the log but {_short(derived)} "
                         f"when re-derived{f' ({why})' if why else ''}; the log belongs to another regimen, "
                         "seed or version")


def _short(v: Any) -> str:
    text = json.dumps(v, allow_nan=True) if not isinstance(v, str) else repr(v)
    return text if len(text) <= 200 else text[:197] + "..."


def record_floats(a) -> list[float | None]:
    """A vector as a record's list of floats, ``None`` where a value is not finite."""
    return [None if not math.isfinite(v) else float(v) for v in np.asarray(a, float).ravel()]


def compact_outcome(outcome: TrialOutcome) -> dict[str, Any]:
    """The outcome as a record's ``outcome``, without large arrays (trajectories stay out of the log)."""
    rec = outcome.to_record()
    rec["info"] = {k: v for k, v in rec["info"].items()
                   if not isinstance(v, list) or len(v) <= 16}
    return rec


def _array(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def dumps_line(obj: Mapping) -> str:
    """A JSON object as a canonical log line (sorted keys, compact, no NaN)."""
    return json.dumps(jsonable(obj), sort_keys=True, allow_nan=False, separators=(",", ":"))


_VECTORS = ("x0", "xf_target", "h", "h_stage", "xf")


@dataclass(frozen=True, eq=False)
class TrialRecord:
    """One executed trial, as logged.

    Vectors are float arrays with NaN where the log has ``null``; ``error`` is
    None when the trial was not scored (infeasible, or a demonstration whose
    target was not yet defined). ``outcome`` is the backend's outcome record
    (:func:`compact_outcome`: :meth:`kickctl.backends.contract.TrialOutcome.to_record`, large
    arrays left out); :meth:`trial_outcome` gives it typed.
    """

    trial: int
    stage: int
    stage_name: str
    kind: str                       #: "demo" | "goal" | "practice" | "rollout"
    goal: int
    x0: np.ndarray
    xf_target: np.ndarray
    h: np.ndarray
    h_stage: np.ndarray
    xf: np.ndarray
    error: float | None
    success: bool
    feasible: bool
    reason: str | None
    walk: dict | None
    noise_seed: tuple[int, ...]
    outcome: dict = field(repr=False)
    aim: np.ndarray | None = None   #: where a stage aiming a prior aimed it
    #: the learners' hyper-parameter refits this trial led to (version 2): ``{"stage", "n", "theta"}`` each
    model: tuple | None = None

    # -- reading and writing ------------------------------------------------
    @classmethod
    def from_json(cls, d: Mapping[str, Any], *, version: int = TRIAL_RECORD_VERSION) -> "TrialRecord":
        """A record from one parsed log line of format ``version``; ValueError if it is not one."""
        if version not in READ_VERSIONS:
            raise ValueError(f"trial record version {version} is not known to this kickctl "
                             f"(it reads versions {', '.join(map(str, READ_VERSIONS))}); upgrade kickctl")
        try:
            return cls(
                trial=int(d["trial"]), stage=int(d["stage"]), stage_name=str(d.get("stage_name", d["stage"])),
                kind=str(d["kind"]), goal=int(d.get("goal", 0)),
                **{k: _array(d[k]) for k in _VECTORS},
                error=None if d.get("error") is None else float(d["error"]),
                success=bool(d.get("success", False)), feasible=bool(d["feasible"]), reason=d.get("reason"),
                walk=d.get("walk"), noise_seed=tuple(int(w) for w in d.get("noise_seed") or ()),
                outcome=dict(d.get("outcome") or {}),
                aim=_array(d["aim"]) if d.get("aim") is not None else None,
                model=_model(d.get("model")) if version >= 2 else None)
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"not a trial record ({type(e).__name__}: {e})") from None

    def to_json(self) -> dict[str, Any]:
        """The record as the log's JSON object."""
        d: dict[str, Any] = {
            "trial": self.trial, "stage": self.stage, "stage_name": self.stage_name, "kind": self.kind,
            "goal": self.goal, **{k: record_floats(getattr(self, k)) for k in _VECTORS},
            "error": self.error, "success": bool(self.success), "feasible": bool(self.feasible),
            "reason": self.reason, "walk": self.walk, "noise_seed": list(self.noise_seed), "outcome": self.outcome,
        }
        if self.aim is not None:
            d["aim"] = record_floats(self.aim)
        if self.model:
            d["model"] = [dict(e) for e in self.model]
        return d

    def line(self) -> str:
        """The record as one log line (without its newline)."""
        return dumps_line(self.to_json())

    def __eq__(self, other) -> bool:
        return isinstance(other, TrialRecord) and self.line() == other.line()

    __hash__ = None  # mutable arrays inside

    def trial_outcome(self):
        """The outcome as a :class:`~kickctl.backends.contract.TrialOutcome`."""
        return TrialOutcome.from_record(self.outcome)


def _model(value) -> tuple | None:
    """A record's ``model`` checked: a list of ``{"stage": int, "n": int, "theta": [[float, ...], ...]}``."""
    if value is None:
        return None
    if not isinstance(value, list):
        raise TypeError(f"model must be a list of refits, got {type(value).__name__}")
    out = []
    for e in value:
        if not isinstance(e, Mapping) or set(e) != {"stage", "n", "theta"} or not isinstance(e["theta"], list):
            raise ValueError(f"a refit of model must be {{stage, n, theta: [[...], ...]}}, got {_short(e)}")
        theta = [[float(v) for v in t] for t in e["theta"]]
        if not all(math.isfinite(v) for t in theta for v in t):
            raise ValueError(f"a refit's theta must be finite, got {_short(e['theta'])}")
        out.append({"stage": int(e["stage"]), "n": int(e["n"]), "theta": theta})
    return tuple(out)


@dataclass(frozen=True, eq=False)
class UnreachableGoal:
    """A goal the episode found no executable kick for: a line of the trial log that is not a trial.

    Nothing was sent to the backend and no trial is counted; ``trial`` is the
    number of trials before it (the next trial's number), ``kind`` the kind of
    trial that was to run, ``why`` one of :data:`UNREACHABLE_REASONS`, ``h``
    the kick the learner would have sent (None when it had none). Its line
    holds ``"event": "unreachable"``, which no trial's has: readers of trials
    (:func:`as_records`) pass over it, the episode's replay checks it
    (:meth:`ReplayComparator.check_event`).
    """

    trial: int
    stage: int
    stage_name: str
    kind: str
    goal: int
    x0: np.ndarray
    xf_target: np.ndarray
    why: str
    h: np.ndarray | None = None

    event = "unreachable"

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "UnreachableGoal":
        try:
            return cls(trial=int(d["trial"]), stage=int(d["stage"]), stage_name=str(d["stage_name"]),
                       kind=str(d["kind"]), goal=int(d["goal"]), x0=_array(d["x0"]), xf_target=_array(d["xf_target"]),
                       why=str(d["why"]), h=None if d.get("h") is None else _array(d["h"]))
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"not an unreachable-goal record ({type(e).__name__}: {e})") from None

    def to_json(self) -> dict[str, Any]:
        return {"event": self.event, "trial": self.trial, "stage": self.stage, "stage_name": self.stage_name,
                "kind": self.kind, "goal": self.goal, "x0": record_floats(self.x0),
                "xf_target": record_floats(self.xf_target), "why": self.why,
                "h": None if self.h is None else record_floats(self.h)}

    def line(self) -> str:
        return dumps_line(self.to_json())


#: Why a goal is unreachable (:class:`UnreachableGoal`'s ``why``).
UNREACHABLE_REASONS = {
    "no_feasible_kick": "no kick the learner found for it would be executed (refused before moving)",
    "feasible_kicks_miss": "the best executable kick is predicted to miss it by far more than the tolerance",
    "refused": "the kick chosen for it would be refused before moving",
    "box_kicks_miss": "the best kick in the h box, held on its end, is predicted to miss it by far more than the "
                      "tolerance, and so is the mean's own optimum (reach: limits)",
}


def log_entry(d: Mapping[str, Any] | TrialRecord | UnreachableGoal, *,
              version: int = TRIAL_RECORD_VERSION) -> "TrialRecord | UnreachableGoal":
    """One parsed log line (or an entry already) as a :class:`TrialRecord` or an :class:`UnreachableGoal`."""
    if isinstance(d, (TrialRecord, UnreachableGoal)):
        return d
    if d.get("event") == UnreachableGoal.event:
        return UnreachableGoal.from_json(d)
    return TrialRecord.from_json(d, version=version)


def as_log(items: Iterable) -> list:
    """The entries of a log, in order: :class:`TrialRecord` and :class:`UnreachableGoal` (:func:`log_entry`)."""
    return [log_entry(r) for r in items]


def as_records(items: Iterable[TrialRecord | UnreachableGoal | Mapping]) -> list[TrialRecord]:
    """Records from records or parsed log lines (this version's format); the log's other entries
    (:class:`UnreachableGoal`) are passed over."""
    return [r for r in as_log(items) if isinstance(r, TrialRecord)]


# ---------------------------------------------------------------------------
# the comparator
# ---------------------------------------------------------------------------

#: walk entries that are normalised quantities (compared within the tolerance of 1), all others exactly
_WALK_FLOATS = ("point", "distance")


@dataclass(frozen=True)
class ReplayComparator:
    """Checks a re-derived trial against the logged one (see the module docstring).

    Parameters
    ----------
    x0_span, xf_span, h_span : array
        The declared ranges of the task's x0 and xf components and of the parameter space.
    tolerance : float
        The fraction of a range two values may differ by (default :data:`REPLAY_TOLERANCE`).
    exact : bool
        Require the same record, value for value (one machine: the same bits), as a byte check does.
    models : bool
        Optimise each logged refit's hyper-parameters again and check them against the log's (within the
        tolerance of 1; exactly with ``exact``); by default the logged ones are taken as they are.
    worst : dict, optional
        Filled with the largest deviation seen per field, as a fraction of the field's range
        (outcomes: relative to ``max(1, |logged|)``); for measuring what another machine changes.
    """

    x0_span: np.ndarray
    xf_span: np.ndarray
    h_span: np.ndarray
    tolerance: float = REPLAY_TOLERANCE
    exact: bool = False
    worst: dict | None = None
    models: bool = False

    @classmethod
    def of(cls, task, h_space, **kw) -> "ReplayComparator":
        return cls(np.array([c.span for c in task.x0], float), np.array([c.span for c in task.xf], float),
                   np.asarray(h_space.high, float) - np.asarray(h_space.low, float), **kw)

    # -- one value ---------------------------------------------------------
    def _vector(self, trial: int, name: str, logged, derived, span) -> None:
        a, b = np.asarray(logged, float), np.asarray(derived, float)
        if a.shape != b.shape:
            raise ReplayMismatch(trial, name, record_floats(a), record_floats(b), "lengths differ")
        fa, fb = np.isfinite(a), np.isfinite(b)
        if not np.array_equal(fa, fb):
            j = int(np.argmax(fa != fb))
            raise ReplayMismatch(trial, f"{name}[{j}]", _num(a[j]), _num(b[j]), "one is not finite")
        dev = np.where(fa, np.abs(np.where(fa, a, 0.0) - np.where(fb, b, 0.0)), 0.0) / np.broadcast_to(span, a.shape)
        self._note(name, float(dev.max()) if dev.size else 0.0)
        if self.exact:
            bad = fa & (a != b)
        else:
            bad = dev > self.tolerance
        if bad.any():
            j = int(np.argmax(bad))
            raise ReplayMismatch(trial, f"{name}[{j}]", _num(a[j]), _num(b[j]),
                                 self._why(a[j], b[j], float(np.broadcast_to(span, a.shape)[j])))

    def _why(self, a, b, span: float) -> str:
        if self.exact:
            return "an exact replay on the recording machine wants equal values"
        return f"they differ by {abs(a - b) / span:.3g} of the component's range, tolerance {self.tolerance:g}"

    def _note(self, name: str, deviation: float) -> None:
        if self.worst is not None:
            self.worst[name] = max(self.worst.get(name, 0.0), deviation)

    def _equal(self, trial: int, name: str, logged, derived) -> None:
        if logged != derived:
            raise ReplayMismatch(trial, name, logged, derived)

    # -- a whole record ----------------------------------------------------
    def check(self, logged: TrialRecord, derived: TrialRecord) -> None:
        """Raise :class:`ReplayMismatch` unless ``derived`` is ``logged`` (decisions equal, values close)."""
        t = logged.trial
        for name in ("trial", "stage", "stage_name", "kind", "goal", "success", "feasible", "reason", "noise_seed"):
            self._equal(t, name, getattr(logged, name), getattr(derived, name))
        self._vector(t, "x0", logged.x0, derived.x0, self.x0_span)
        self._vector(t, "xf_target", logged.xf_target, derived.xf_target, self.xf_span)
        self._vector(t, "h", logged.h, derived.h, self.h_span)
        self._vector(t, "h_stage", logged.h_stage, derived.h_stage, self.h_span)
        self._vector(t, "xf", logged.xf, derived.xf, self.xf_span)
        if (logged.aim is None) != (derived.aim is None):
            raise ReplayMismatch(t, "aim", logged.aim is not None and record_floats(logged.aim),
                                 derived.aim is not None and record_floats(derived.aim))
        if logged.aim is not None:
            self._vector(t, "aim", logged.aim, derived.aim, self.xf_span)
        if (logged.error is None) != (derived.error is None):
            raise ReplayMismatch(t, "error", logged.error, derived.error, "one trial is scored, the other not")
        if logged.error is not None:
            self._vector(t, "error", [logged.error], [derived.error], float(np.max(self.xf_span)))
        self._walk(t, logged.walk, derived.walk)
        self.outcomes(t, logged.outcome, derived.outcome)
        if self.exact:  # and nothing else differs either: the line the episode would write is the logged one
            a, b = logged.to_json(), derived.to_json()
            a.pop("model", None)  # the refits: compared once they ran (fitted_state)
            b.pop("model", None)
            a["outcome"], b["outcome"] = _without_session(a["outcome"]), _without_session(b["outcome"])
            if dumps_line(a) != dumps_line(b):
                key = next(k for k in sorted(set(a) | set(b)) if dumps_line({k: a.get(k)}) != dumps_line({k: b.get(k)}))
                raise ReplayMismatch(t, key, a.get(key), b.get(key), "an exact replay wants the logged record")

    def check_event(self, logged: UnreachableGoal, derived: UnreachableGoal) -> None:
        """Raise :class:`ReplayMismatch` unless the re-derived unreachable goal is the logged one
        (where, which stage, goal and kind, and why, equal; x0 and target within the tolerance)."""
        t = logged.trial
        for name in ("trial", "stage", "stage_name", "kind", "goal", "why"):
            self._equal(t, f"unreachable {name}", getattr(logged, name), getattr(derived, name))
        self._vector(t, "unreachable x0", logged.x0, derived.x0, self.x0_span)
        self._vector(t, "unreachable xf_target", logged.xf_target, derived.xf_target, self.xf_span)

    def fitted_state(self, t: int, logged: tuple | None, derived: Sequence[Mapping]) -> None:
        """Check the refits trial ``t`` led to against the logged ones: the same stages and data sizes
        (their hyper-parameters are the log's, or were checked by :meth:`refit`). A log without them
        (version 1) leaves them to the re-derivation."""
        if logged is None:
            return
        self._equal(t, "model", [(e["stage"], e["n"]) for e in logged], [(e["stage"], e["n"]) for e in derived])

    def refit(self, t: int, stage: int, n: int, logged, derived) -> None:
        """Check a refit's hyper-parameters optimised again (``derived``) against the logged ones, each
        GP's log hyper-parameters within the tolerance (exactly on the recording machine)."""
        if len(logged) != len(derived):
            raise ReplayMismatch(t, f"model[stage {stage}, n {n}]", len(logged), len(derived), "GPs differ")
        for j, (a, b) in enumerate(zip(logged, derived)):
            self._vector(t, f"model[stage {stage}, n {n}].theta[{j}]", a, b, 1.0)

    def _walk(self, t: int, logged: dict | None, derived: dict | None) -> None:
        if logged is None or derived is None:
            self._equal(t, "walk", logged, derived)
            return
        self._equal(t, "walk keys", sorted(logged), sorted(derived))
        for k in logged:
            if k in _WALK_FLOATS and logged[k] is not None and derived[k] is not None:
                self._vector(t, f"walk.{k}", np.atleast_1d(np.asarray(logged[k], float)),
                             np.atleast_1d(np.asarray(derived[k], float)), 1.0)
            else:
                self._equal(t, f"walk.{k}", logged[k], derived[k])

    def outcomes(self, t: int, logged: Mapping, derived: Mapping, *, rtol: float | None = None,
                 atol: float | None = None) -> None:
        """Compare two outcome records: flags and reasons exactly, numbers within ``atol + rtol * |logged|``
        (default: the tolerance, relative and absolute; exact on the recording machine). ``info``'s session
        keys are left out."""
        if self.exact:
            rtol = atol = 0.0
        rtol = self.tolerance if rtol is None else rtol
        atol = self.tolerance if atol is None else atol
        _tree(t, "outcome", _without_session(logged), _without_session(derived), rtol, atol, self.worst)


def _without_session(outcome: Mapping) -> dict:
    out = dict(outcome)
    if isinstance(out.get("info"), dict):
        out["info"] = {k: v for k, v in out["info"].items() if k not in SESSION_KEYS}
    return out


def _num(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _tree(t: int, path: str, a, b, rtol: float, atol: float, worst: dict | None = None) -> None:
    """Compare two JSON trees: numbers (not bools) within tolerance, everything else exactly."""
    if isinstance(a, dict) and isinstance(b, dict):
        if sorted(a) != sorted(b):
            raise ReplayMismatch(t, f"{path} keys", sorted(a), sorted(b))
        for k in a:
            _tree(t, f"{path}.{k}", a[k], b[k], rtol, atol, worst)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            raise ReplayMismatch(t, f"{path} length", len(a), len(b))
        for j, (x, y) in enumerate(zip(a, b)):
            _tree(t, f"{path}[{j}]", x, y, rtol, atol, worst)
    elif _is_number(a) and _is_number(b):
        if worst is not None:
            key = path.split("[")[0]
            worst[key] = max(worst.get(key, 0.0), abs(a - b) / max(1.0, abs(a)))
        d = abs(a - b)
        if not (d <= atol or d <= atol + rtol * abs(a)):
            raise ReplayMismatch(t, path, a, b, f"beyond atol {atol:g} + rtol {rtol:g}")
    elif a != b or type(a) is not type(b):
        raise ReplayMismatch(t, path, a, b)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def as_logged(record: TrialRecord) -> TrialRecord:
    """``record`` as it reads back from a log (through its JSON line: non-finite values as the log holds them)."""
    return TrialRecord.from_json(json.loads(record.line()))


def read_back(records: Iterable[TrialRecord]) -> list[TrialRecord]:
    """``records`` as they read back from a log."""
    return [as_logged(r) for r in records]
