"""A stage's learner: one interface for locally weighted regression and its peers.

A stage's learner maps the stage's input ``u`` (its x0 projection and its
wanted xf projection, physical units) to the stage's own h components
(:class:`~kickctl.learning.stages.StageStack` puts them into the full h
vector). :func:`make_learner` builds the one a stage's regimen asks for:

* :class:`LWRLearner` (``learner: {kind: lwr}``, the paper's): the
  associative memory's locally weighted regression
  (:meth:`~kickctl.learning.memory.Memory.predict`), unchanged.
* :class:`GPInverseLearner` (``kind: gp-inverse``): a Gaussian-process
  inverse model u -> h (:class:`~kickctl.learning.gp.GPInverse`).
* :class:`GPForwardLearner` (``kind: gp-forward``, the default): a Gaussian-process
  forward model (x0 projection, h) -> xf projection, and for a goal the h its
  multi-start solve finds in the box h may take
  (:class:`~kickctl.learning.gp.GPForward`).
* :class:`BoTorchLearner` (``kind: botorch``, the ``bo`` extra): contextual
  Bayesian optimisation in BoTorch over the same forward model's inputs, h for a
  goal maximising an acquisition on ``-||f(x0, h) - target||`` in the box
  (:class:`~kickctl.learning.bo.BoTorchForward`).
* :class:`CREPSLearner` (``strategy: creps``): the mean of a contextual REPS
  policy (:class:`~kickctl.learning.creps.ContextualREPS`), improved from
  batches of rollouts instead of from the memory.
* :class:`GPREPSLearner` (``strategy: gpreps``): the same policy, improved from
  artificial rollouts of a GP forward model learned from the real ones
  (GPREPS, Kupcsik et al. 2017).

Every learner answers ``predict(memory, u, box) -> (h, info)``, with
``info["predicted_error"]`` always present: how wrong the learner expects its
answer to be, for choosing where to practise (larger is less certain). Its
unit is the learner's own, so compare it only between queries of one learner:

* LWR: ``sqrt(press * query_leverage)`` (:mod:`kickctl.learning.design`): the
  local fit's leave-one-out criterion (the residual variance there, summed over
  the stage's h components) times the leverage a point at the query would
  have, the variance of the local estimate at the query, in h units; infinite
  for the weighted-mean fallback, which has no criterion.
* GP inverse: the posterior standard deviations over the outputs' prior ones
  (dimensionless, 0 certain, sqrt(p) knowing nothing).
* GP forward and BoTorch: the expected outcome error at the h returned
  (posterior), in the stage's xf units.
* C-REPS and GPREPS: ``sqrt(-V(s))``, the value baseline of the last update at the
  context (the sampling policy's expected outcome error, xf units); infinite
  before the first update.

``box`` is ``(low, high)`` of what the stage's output may take (absolute h for
the first stage, the correction on top of the frozen stages for a later one),
computed only for learners whose ``uses_box`` is true (the forward models).

A learner whose ``solves_feasible`` is true (the GP forward model) also takes
``feasible``, a plain predicate ``feasible(Y) -> bool array`` on rows of its own
output (what the world would execute; :meth:`StageStack.stage_output
<kickctl.learning.stages.StageStack.stage_output>` builds it), and answers the best
feasible point its solve finds; the others' answers are projected onto the
feasible set by the stack.

Every learner sees the stage's trials in log order through ``observe`` (the
memory-based ones learn from the memory and ignore it), so that the episode
and a model rebuilt from the trial log are the same function of the same
records. Nothing here draws from the episode's generator except
:meth:`CREPSLearner.sample`; the Gaussian-process models' seeds are pure
functions of the stage index and of the memory size (module functions below),
so a rebuilt model predicts bit for bit what the live one did.

scikit-learn is imported only for a Gaussian-process model's ``kernels`` (the numerics are kickctl's), BoTorch
(the ``bo`` extra) only when the BoTorch learner is; :func:`check_available`
tells beforehand.

The interface is :mod:`kickctl.learning.interface` and the policy-search learners are
:mod:`kickctl.learning.policy_search` (both served here too); this module holds the learners that
answer from the memory and :func:`make_learner`, which picks a stage's.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from kickctl.learning.design import predicted_error as lwr_predicted_error
from kickctl.learning.interface import Learner, Observation
from kickctl.learning.memory import Memory
from kickctl.learning.params import LWRParams
from kickctl.learning.policy_search import CREPSLearner, GPREPSLearner
from kickctl.regimen.schema import (POLICY_SEARCHES, RL_KINDS, BoTorchSpec, CREPSSpec, GPForwardSpec, GPInverseSpec,
                                    GPREPSSpec, Regimen)

__all__ = ["Learner", "Observation", "LWRLearner", "GPInverseLearner", "GPForwardLearner", "BoTorchLearner",
           "CREPSLearner", "GPREPSLearner", "make_learner", "check_available", "BO_EXTRA"]

#: The optional extra that holds BoTorch (and torch).
BO_EXTRA = "bo"


class _MemoryLearner:
    """A learner that learns from the memory alone."""

    uses_box = False
    uses_memory = True
    solves_feasible = False

    def observe(self, obs: Observation) -> None:
        """Nothing to do: the stage's memory holds what this learner needs."""


class LWRLearner(_MemoryLearner):
    """Locally weighted regression over the stage's memory (the paper's learner)."""

    def __init__(self, params: LWRParams):
        self.params = params

    def predict(self, memory, u, box=None):
        """:meth:`Memory.predict <kickctl.learning.memory.Memory.predict>`, with ``predicted_error``."""
        h, info = memory.predict(u, self.params)
        info["predicted_error"] = lwr_predicted_error(info)
        return h, info


class _GPLearner(_MemoryLearner):
    """The part both Gaussian-process learners share: the model refitted when the memory grew."""

    def __init__(self, model):
        self.model = model
        self._fitted = -1  # memory size the model was fitted to
        self._carried: tuple[np.ndarray, np.ndarray] | None = None

    def carry(self, U: np.ndarray, H: np.ndarray) -> None:
        """Take another run's experiences of this stage (stage inputs ``U``, h components ``H``; ``--init-from``)
        into the model, before the memory's own: the model's inputs get a last x0 component, the source flag
        (:data:`~kickctl.learning.gp.SOURCE_FLAG` for a carried experience, 0 for an own one), and the
        hyper-parameters are refitted after each of the first own experiences
        (:func:`~kickctl.learning.gp.carried_refit_sizes`). See :class:`~kickctl.learning.stages.CarriedExperiences`."""
        self._carried = (np.asarray(U, float), np.asarray(H, float))
        self._fitted = -1

    def fitted_state(self, memory: Memory, fit: bool) -> list[tuple[int, tuple]]:
        """The model's hyper-parameter refits since the last call, ``(n, thetas)`` each
        (:meth:`GPForward.take_refits <kickctl.learning.gp.GPForward.take_refits>`); with ``fit``, the model
        fitted to ``memory`` first, so that a refit at its size runs now, not at the next prediction
        (the same model: it is a function of the data). BoTorch's torch fit is not kept: none."""
        if not hasattr(self.model, "take_refits"):
            return []
        if fit and (len(memory) > 0 or self._carried is not None):
            self._fit_if_grown(memory)
        return self.model.take_refits()

    def keep(self, n: int, thetas, verify=None) -> None:
        """Use the logged hyper-parameters ``thetas`` for the model's refit at data size ``n``
        (:meth:`GPForward.keep <kickctl.learning.gp.GPForward.keep>`); ``verify(n, kept, derived)``, if
        given, is shown each such refit optimised again."""
        if hasattr(self.model, "keep"):
            self.model.keep(n, thetas)
            self.model.verify = verify

    def _fit_if_grown(self, memory: Memory) -> None:
        if len(memory) != self._fitted:
            U, H = memory.arrays()
            self._fit(U, H, memory.scale)
            self._fitted = len(memory)

    def _flagged(self, U: np.ndarray, H: np.ndarray):
        """The model's data: the carried experiences (if any) before ``(U, H)``, with the source flag as a
        last input column (None without carried ones), and how many are carried."""
        if self._carried is None:
            return U, H, None, 0
        from kickctl.learning.gp import SOURCE_FLAG

        Uc, Hc = self._carried
        flag = np.concatenate([np.full(len(Uc), SOURCE_FLAG), np.zeros(len(U))])[:, None]
        return np.concatenate([Uc, U.reshape(-1, Uc.shape[1])]), np.concatenate([Hc, H.reshape(-1, Hc.shape[1])]), \
            flag, len(Uc)

    def _query_flag(self, memory: Memory) -> np.ndarray:
        """The source flag of a query (empty without carried experiences): this run's world, or, while the
        memory is empty, the carried world the model knows alone."""
        if self._carried is None:
            return np.empty(0)
        from kickctl.learning.gp import SOURCE_FLAG

        return np.array([SOURCE_FLAG if len(memory) == 0 else 0.0])


class GPInverseLearner(_GPLearner):
    """A Gaussian-process inverse model from the normalised stage input to the stage's h components.

    Parameters
    ----------
    spec : GPInverseSpec
        The regimen's options.
    stage : int
        The stage's index: the seed of the hyper-parameter optimiser's restarts.
    """

    def __init__(self, spec: GPInverseSpec, stage: int):
        from kickctl.learning.gp import GPInverse

        super().__init__(GPInverse(**spec.gp_options(), seed=stage))

    def _fit(self, U, H, scale):
        U, H, flag, carried = self._flagged(U, H)
        U = U / scale
        self.model.fit(U if flag is None else np.concatenate([U, flag], axis=1), H, carried=carried)

    def predict(self, memory, u, box=None):
        """The posterior mean (refitted if the memory grew); ``info`` as :meth:`GPInverse.predict
        <kickctl.learning.gp.GPInverse.predict>`."""
        self._fit_if_grown(memory)
        return self.model.predict(np.concatenate([memory.normalise(u), self._query_flag(memory)]))


class _ForwardLearner(_GPLearner):
    """A forward model (x0 projection, h) -> xf projection solved for each goal in its box: the inputs
    normalised (x0 by its ranges, h as ``(h - offset) / span``), the outputs in physical units, and
    each solve's random numbers from ``default_rng([stage, len(memory)])``."""

    uses_box = True

    def __init__(self, model, stage: int, n_x0: int, offset: np.ndarray, span: np.ndarray):
        super().__init__(model)
        self.stage, self.n_x0 = stage, n_x0
        self.offset, self.span = np.asarray(offset, float), np.asarray(span, float)

    def _fit(self, U, H, scale):
        n = self.n_x0
        U, H, flag, carried = self._flagged(U, H)
        X0 = U[:, :n] / scale[:n]
        if flag is not None:
            self.model.fit(np.concatenate([X0, flag], axis=1), (H - self.offset) / self.span, U[:, n:],
                           carried=carried)
        else:
            self.model.fit(X0, (H - self.offset) / self.span, U[:, n:])

    def _x0(self, memory, u) -> np.ndarray:
        """The model's x0 input for the stage input ``u``: normalised, with the query's source flag."""
        return np.concatenate([np.asarray(u, float)[:self.n_x0] / memory.scale[:self.n_x0], self._query_flag(memory)])

    def _solve(self, memory, u, box, **options):
        """The model's ``solve`` for the goal ``u`` in ``box`` (refitted if the memory grew), in h units."""
        self._fit_if_grown(memory)
        u = np.asarray(u, float)
        low, high = ((np.asarray(b, float) - self.offset) / self.span for b in box)
        rng = np.random.default_rng([self.stage, len(memory)])
        h, info = self.model.solve(self._x0(memory, u), u[self.n_x0:], low, high, rng=rng, **options)
        return self.offset + h * self.span, info

    def _normalised(self, feasible):
        """``feasible`` (on h units) as a predicate on the model's normalised h (None stays None)."""
        if feasible is None:
            return None
        return lambda Hn: feasible(self.offset + np.asarray(Hn, float) * self.span)


class GPForwardLearner(_ForwardLearner):
    """A Gaussian-process forward model (x0 projection, h) -> xf projection, solved for each goal.

    The model's inputs are the stage input's x0 part divided by its ranges and
    the h components as ``(h - offset) / span`` (``offset`` the box's low end
    for the first stage, whose h is absolute, 0 for a later stage's
    corrections); its outputs are the achieved xf projection in physical units.
    The random starts of each solve are drawn from
    ``default_rng([stage, len(memory)])``.

    Parameters
    ----------
    spec : GPForwardSpec
        The regimen's options (model and solve).
    stage : int
        The stage's index (seeds).
    n_x0 : int
        Length of the stage input's x0 part.
    offset, span : ndarray
        Of the stage's h components (see above).
    """

    def __init__(self, spec: GPForwardSpec, stage: int, n_x0: int, offset: np.ndarray, span: np.ndarray):
        from kickctl.learning.gp import GPForward

        super().__init__(GPForward(**spec.gp_options(), seed=stage), stage, n_x0, offset, span)
        self.solve_options = spec.model_dump(include={"starts", "data_starts", "variance_weight"})

    solves_feasible = True

    def predict(self, memory, u, box, feasible=None, **solve):
        """The solve's h for the goal ``u`` inside ``box`` (with ``feasible``, the best feasible point it
        finds); ``info`` as :meth:`GPForward.solve <kickctl.learning.gp.GPForward.solve>`. ``solve``: solve
        options that replace the regimen's for this call (``variance_weight=0.0``: the mean's own optimum)."""
        return self._solve(memory, u, box, feasible=self._normalised(feasible), **{**self.solve_options, **solve})

    def predict_many(self, memory, U, boxes, feasible=None):
        """:meth:`predict` for several goals at once (one vectorised solve, the same answers):
        ``U`` (k, d) stage inputs, ``boxes`` a sequence of k ``(low, high)``, ``feasible`` None or k
        predicates; a list of ``(h, info)``."""
        self._fit_if_grown(memory)
        U = np.asarray(U, float).reshape(len(boxes), -1)
        n = self.n_x0
        lows = [(np.asarray(b[0], float) - self.offset) / self.span for b in boxes]
        highs = [(np.asarray(b[1], float) - self.offset) / self.span for b in boxes]
        rngs = [np.random.default_rng([self.stage, len(memory)]) for _ in boxes]
        X0 = np.array([self._x0(memory, u) for u in U]).reshape(len(U), -1)
        checks = None if feasible is None else [self._normalised(f) for f in feasible]
        out = self.model.solve_many(X0, U[:, n:], lows, highs, rngs=rngs, feasible=checks, **self.solve_options)
        return [(self.offset + h * self.span, info) for h, info in out]

    def outcome(self, memory, u, h) -> dict:
        """The model's predictive distribution of the outcome of the experience ``(u, h)`` (a stage input
        and the stage's own h components, as :meth:`Memory.add <kickctl.learning.memory.Memory.add>` takes
        them) from ``memory`` as it is: ``predicted`` (the mean of the stage's xf components), ``std``
        (latent) and ``noise_std`` (the fitted observation noise), per component, output units. Asked before
        an experience is stored, it is the model's honest prediction of it."""
        self._fit_if_grown(memory)
        u = np.asarray(u, float)
        mean, info = self.model.predict(self._x0(memory, u), (np.asarray(h, float) - self.offset) / self.span)
        return {"predicted": mean, "std": info["std"], "noise_std": info["noise_std"]}


class BoTorchLearner(_ForwardLearner):
    """Contextual Bayesian optimisation in BoTorch: a forward model (x0 projection, h) -> xf projection,
    and for a goal the h in the box that maximises the acquisition with the context held fixed.

    The model's inputs and outputs are :class:`GPForwardLearner`'s (x0 by its ranges, h as
    ``(h - offset) / span``, outcomes in physical units). The model's fits are seeded by the stage's
    index and their size, each solve by ``default_rng([stage, len(memory)])`` (the torch seeds of
    :class:`~kickctl.learning.bo.BoTorchForward` are drawn from it), so a model rebuilt from a log
    predicts what the live one did.

    Parameters are :class:`GPForwardLearner`'s, with a :class:`~kickctl.regimen.schema.BoTorchSpec`.
    """

    def __init__(self, spec: BoTorchSpec, stage: int, n_x0: int, offset: np.ndarray, span: np.ndarray):
        from kickctl.learning.bo import BoTorchForward

        super().__init__(BoTorchForward(**spec.bo_options(), seed=stage), stage, n_x0, offset, span)

    def predict(self, memory, u, box):
        """The acquisition's h for the goal ``u`` inside ``box``; ``info`` as :meth:`BoTorchForward.solve
        <kickctl.learning.bo.BoTorchForward.solve>`."""
        return self._solve(memory, u, box)


def _draw_input(plan, rng: np.random.Generator) -> np.ndarray:
    """A stage input drawn from ``plan``'s conditions (a goal, as the stage draws its own)."""
    return plan.input_of(*plan.draw_goal(rng))


def make_learner(plan, h_space, h_idx: np.ndarray) -> Learner:
    """The learner of one stage (a :class:`~kickctl.learning.stages.StagePlan`), for its h components ``h_idx``."""
    idx = np.asarray(h_idx, dtype=int)
    low, high = np.asarray(h_space.low, float)[idx], np.asarray(h_space.high, float)[idx]
    first = plan.index == 0
    if plan.spec.strategy in POLICY_SEARCHES:
        initial = np.asarray(h_space.nominal, float)[idx] if first else np.zeros(idx.size)
        centre = 0.5 * (plan.input_low + plan.input_high)
        miss = float(np.linalg.norm(plan.scale[plan.n_x0:]))
        if plan.spec.strategy == "creps":
            return CREPSLearner(plan.spec.creps or CREPSSpec(), centre, plan.input_high - plan.input_low, high - low,
                                initial, miss)
        return GPREPSLearner(plan.spec.gpreps or GPREPSSpec(), centre, plan.input_high - plan.input_low, high - low,
                             initial, miss, stage=plan.index, n_x0=plan.n_x0, scale=plan.scale,
                             offset=low if first else np.zeros(idx.size), box=(low, high) if first else None,
                             draw=partial(_draw_input, plan))
    spec = plan.learner
    if isinstance(spec, BoTorchSpec):
        return BoTorchLearner(spec, plan.index, plan.n_x0, low if first else np.zeros(idx.size), high - low)
    if isinstance(spec, GPForwardSpec):
        return GPForwardLearner(spec, plan.index, plan.n_x0, low if first else np.zeros(idx.size), high - low)
    if isinstance(spec, GPInverseSpec):
        return GPInverseLearner(spec, plan.index)
    return LWRLearner(spec.params())


def check_available(regimen: Regimen) -> None:
    """Raise ImportError, naming the extra, if a learner ``regimen`` asks for needs a package not installed."""
    kinds = {regimen.learner_for(st).kind for st in regimen.stages if st.strategy not in POLICY_SEARCHES}
    if kinds & set(RL_KINDS):
        from kickctl.learning.rl import RL_EXTRA

        try:
            import cma  # noqa: F401
            import gymnasium  # noqa: F401
            import stable_baselines3  # noqa: F401
            import torch  # noqa: F401
        except ImportError as e:
            kind = sorted(kinds & set(RL_KINDS))[0]
            raise ImportError(f"learner {kind!r} needs Stable-Baselines3, cma, Gymnasium and torch, the {RL_EXTRA!r} "
                              f"extra of kickctl, which is not installed here ({e.name or e}: not found): pip install "
                              f"'kickctl[{RL_EXTRA}]' (from a checkout: pip install -e '.[{RL_EXTRA}]'; a CPU-only torch "
                              "first, as the README says, saves several GB)") from None
    if any(st.strategy == "gpreps" for st in regimen.stages):
        kinds.add("gp-forward")  # a gpreps stage's model
    if "botorch" in kinds:
        try:
            import botorch  # noqa: F401
            import gpytorch  # noqa: F401
            import torch  # noqa: F401
        except ImportError as e:
            raise ImportError(f"learner 'botorch' needs BoTorch and torch, the {BO_EXTRA!r} extra of kickctl, which "
                              f"is not installed here ({e.name or e}: not found): pip install 'kickctl[{BO_EXTRA}]' "
                              f"(from a checkout: pip install -e '.[{BO_EXTRA}]'; a CPU-only torch first, as the "
                              "README says, saves several GB)") from None
    gp = sorted(k for k in kinds if k.startswith("gp-"))
    if gp:
        import importlib.util

        # found, not imported: the models' numerics are kickctl's own, and the import costs seconds
        if importlib.util.find_spec("sklearn") is None:
            raise ImportError(f"learner {gp[0]!r} needs scikit-learn, a dependency of kickctl that is not "
                              "installed here: pip install scikit-learn (or reinstall kickctl)")
