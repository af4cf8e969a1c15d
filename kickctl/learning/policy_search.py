"""The learners of a policy-search stage (``strategy: creps`` / ``gpreps``): a contextual REPS policy
improved from batches of rollouts, real (:class:`CREPSLearner`) or drawn from a learned forward
model (:class:`GPREPSLearner`), instead of answering from the stage's memory.
"""

from __future__ import annotations

import math

import numpy as np

from kickctl.learning.features import design_matrix
from kickctl.learning.interface import Observation
from kickctl.learning.memory import Memory
from kickctl.regimen.schema import CREPSSpec, GPREPSSpec

__all__ = ["CREPSLearner", "GPREPSLearner"]


class CREPSLearner:
    """The policy of a ``strategy: creps`` stage: contextual REPS over the normalised stage input.

    The context of a trial is its wanted stage input, centred on the middle of
    its components' declared ranges (the task's) and divided by their extent. The initial policy
    is fitted to the stage's feasible demonstrations (their achieved inputs as
    contexts) when there are more of them than a linear policy has terms, else
    it is their mean h with no gain (the ``initial`` h when there is none), and
    its exploration std is ``spec.std`` times each h component's range. After
    every ``spec.batch`` rollouts the policy is updated with rewards
    ``R = -error^2``; an infeasible rollout scores the miss error ``miss`` (the
    diagonal of the stage's xf ranges), as the evaluation scores a miss by the
    farthest point of the goal.

    Parameters
    ----------
    spec : CREPSSpec
    centre, extent : ndarray
        Middle and extent of the declared ranges of the stage input's components (physical units).
    span : ndarray
        Range of each of the stage's h components.
    initial : ndarray
        The stage's h components when it has no demonstration.
    miss : float
        Error of an infeasible rollout (the stage's xf units).
    """

    uses_box = False
    uses_memory = False
    solves_feasible = False

    def __init__(self, spec: CREPSSpec, centre, extent, span, initial, miss: float):
        self.spec = spec
        self.centre, self.extent = np.asarray(centre, float), np.asarray(extent, float)
        self.std = spec.std * np.asarray(span, float)
        self.initial = np.asarray(initial, float)
        self.miss = float(miss)
        self._demos: list[tuple[np.ndarray, np.ndarray]] = []
        self._batch: list[tuple[np.ndarray, np.ndarray, float]] = []
        self._policy = None
        self._theta: np.ndarray | None = None  # value baseline of the last update
        self.updates = 0

    def context(self, u) -> np.ndarray:
        """The normalised context of a stage input."""
        return (np.asarray(u, float) - self.centre) / self.extent

    @property
    def policy(self):
        """The current :class:`~kickctl.learning.creps.ContextualREPS` (made from the demonstrations on first use)."""
        from kickctl.learning.creps import ContextualREPS

        if self._policy is None:
            options = self.spec.model_dump(include={"epsilon", "value_features", "min_std"})
            d = self.centre.size
            if len(self._demos) > d + 1:
                S, H = (np.array(x) for x in zip(*self._demos))
                self._policy = ContextualREPS.from_demonstrations(S, H, self.std, **options)
            else:
                mean = np.mean([h for _, h in self._demos], axis=0) if self._demos else self.initial
                self._policy = ContextualREPS(mean, self.std, d, **options)
        return self._policy

    def predict(self, memory, u, box=None):
        """The policy mean at ``u``; ``info``: ``predicted_error``, ``updates`` and the policy's ``std``."""
        s = self.context(u)
        policy = self.policy
        expected = math.inf
        if self._theta is not None:
            degree = 2 if self.spec.value_features == "quadratic" else 1
            value = float(design_matrix(s[None, :], np.zeros(s.size), degree)[0] @ self._theta)
            expected = math.sqrt(max(-value, 0.0))
        return policy.policy_mean(s), {"predicted_error": expected, "updates": self.updates,
                                       "std": np.sqrt(np.diag(policy.covariance))}

    def sample(self, u, rng: np.random.Generator) -> np.ndarray:
        """A draw of the policy at ``u`` (one ``standard_normal(p)`` from ``rng``)."""
        return self.policy.sample(self.context(u), rng)

    def observe(self, obs: Observation) -> None:
        """A demonstration shapes the initial policy; every ``batch`` rollouts update it."""
        if obs.kind == "demo":
            if obs.achieved is not None and self.updates == 0:
                self._demos.append((self.context(obs.achieved), np.asarray(obs.h, float)))
                self._policy = None  # made again from every demonstration so far
            return
        if obs.kind != "rollout":
            return
        error = self.miss if obs.error is None or not math.isfinite(obs.error) else obs.error
        self._batch.append((self.context(obs.target), np.asarray(obs.h, float), -error * error))
        if len(self._batch) == self.spec.batch:
            S, H, R = (np.array(x) for x in zip(*self._batch))
            self._theta = self.policy.update(S, H, R)["theta"]
            self._batch.clear()
            self.updates += 1


class GPREPSLearner(CREPSLearner):
    """The policy of a ``strategy: gpreps`` stage: contextual REPS on artificial rollouts of a learned
    Gaussian-process forward model (GPREPS: Kupcsik, Deisenroth, Peters, Loh, Vadakkepat & Neumann,
    "Model-based contextual policy search for data-efficient generalization of robot skills",
    Artificial Intelligence 2017).

    The policy, its context, its initial fit to the demonstrations and what :meth:`predict`
    answers are :class:`CREPSLearner`'s. What improves it differs: every feasible trial of the
    stage (demonstrations and real rollouts) is an experience of a
    :class:`~kickctl.learning.gp.GPForward` model (x0 projection, h) -> xf projection, with
    :class:`~kickctl.learning.learners.GPForwardLearner`'s inputs (x0 by its ranges, h as
    ``(h - offset) / span``) and the regimen's hyper-parameter schedule. After every ``refit_every``-th real rollout the model is
    refitted on all of them and the policy updated ``updates`` times, each by
    :meth:`ContextualREPS.update <kickctl.learning.creps.ContextualREPS.update>` on ``samples``
    artificial rollouts drawn from ``default_rng([stage, rollouts so far, update])``: a goal from
    the stage's conditions (``draw``), h from the policy (clipped into the h box for the first
    stage, whose h is absolute), the outcome drawn from the model's posterior (its mean plus its
    latent std times a standard normal, per outcome component), reward ``-||outcome -
    target||^2``. A real rollout that was infeasible is in no experience (the model knows only the
    outcomes it saw). Everything is a function of the trial records in log order, so a policy
    rebuilt from a log is the live one.

    Parameters
    ----------
    spec : GPREPSSpec
    centre, extent, span, initial, miss
        As :class:`CREPSLearner`'s.
    stage : int
        The stage's index (seeds).
    n_x0 : int
        Length of the stage input's x0 part.
    scale : ndarray
        The stage input's component ranges (x0's normalise the model's inputs).
    offset : ndarray
        Of the stage's h components (the box's low end for the first stage, 0 for a later one's corrections).
    box : (ndarray, ndarray) or None
        Where artificial h are clipped to (the first stage's h box), None for no clip.
    draw : callable
        ``draw(rng) -> u``: a stage input drawn from the stage's conditions.
    """

    def __init__(self, spec: GPREPSSpec, centre, extent, span, initial, miss: float, *, stage: int, n_x0: int,
                 scale, offset, box, draw):
        super().__init__(spec, centre, extent, span, initial, miss)
        from kickctl.learning.gp import GPForward

        self.model = GPForward(**spec.gp_options(), seed=stage)
        self.stage, self.n_x0 = stage, n_x0
        self.scale = np.asarray(scale, float)
        self.offset, self.span = np.asarray(offset, float), np.asarray(span, float)
        self.box = box
        self.draw = draw
        self._data: list[tuple[np.ndarray, np.ndarray]] = []  # (achieved stage input, h) of feasible trials
        self.rollouts = 0    #: real rollouts observed
        self.refits = 0      #: model refits so far
        self.last_update: dict | None = None  #: the artificial batch and REPS info of the last update

    def observe(self, obs: Observation) -> None:
        """Every feasible trial is an experience of the model; every ``refit_every`` real rollouts the
        model is refitted and the policy updated on artificial rollouts."""
        if obs.kind == "demo" and obs.achieved is not None and self.updates == 0:
            self._demos.append((self.context(obs.achieved), np.asarray(obs.h, float)))
            self._policy = None  # made again from every demonstration so far
        if obs.achieved is not None and obs.kind in ("demo", "rollout"):
            self._data.append((np.asarray(obs.achieved, float), np.asarray(obs.h, float)))
        if obs.kind != "rollout":
            return
        self.rollouts += 1
        if self.rollouts % self.spec.refit_every == 0 and self._data:
            self._refit()
            for k in range(self.spec.updates):
                self._artificial_update(np.random.default_rng([self.stage, self.rollouts, k]))

    def fitted_state(self, memory: Memory, fit: bool) -> list[tuple[int, tuple]]:
        """The model's hyper-parameter refits since the last call (they run as it observes rollouts)."""
        return self.model.take_refits()

    def keep(self, n: int, thetas, verify=None) -> None:
        """Use logged hyper-parameters for the model's refit at data size ``n`` (as a memory learner's ``keep``)."""
        self.model.keep(n, thetas)
        self.model.verify = verify

    def _refit(self) -> None:
        U, H = (np.array(x) for x in zip(*self._data))
        n = self.n_x0
        self.model.fit(U[:, :n] / self.scale[:n], (H - self.offset) / self.span, U[:, n:])
        self.refits += 1

    def artificial_rollouts(self, rng: np.random.Generator):
        """``samples`` artificial rollouts of the current policy on the current model: contexts ``S``
        (normalised), h ``H``, predicted outcomes ``XF`` (drawn from the posterior), targets ``T`` and
        rewards ``R = -||XF - T||^2``."""
        n = self.n_x0
        U = np.array([self.draw(rng) for _ in range(self.spec.samples)])
        S = self.context(U)
        H = self.policy.sample(S, rng)
        if self.box is not None:
            H = np.clip(H, self.box[0], self.box[1])
        Z = rng.standard_normal((len(U), U.shape[1] - n))
        mean, std = self.model.predict_many(U[:, :n] / self.scale[:n], (H - self.offset) / self.span)
        XF = mean + std * Z
        T = U[:, n:]
        R = -np.einsum("ij,ij->i", XF - T, XF - T)
        return S, H, XF, T, R

    def _artificial_update(self, rng: np.random.Generator) -> None:
        S, H, XF, T, R = self.artificial_rollouts(rng)
        info = self.policy.update(S, H, R)
        self._theta = info["theta"]
        self.updates += 1
        self.last_update = {"S": S, "H": H, "XF": XF, "T": T, "R": R, "info": info}
