"""What a stage asks of its learner (:class:`Learner`) and what it tells it of each trial (:class:`Observation`).

Every learner of :mod:`kickctl.learning.learners` and :mod:`kickctl.learning.policy_search` keeps to
this interface; :mod:`kickctl.learning.learners` describes what ``predicted_error`` means for each.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from kickctl.learning.memory import Memory

__all__ = ["Learner", "Observation"]


@dataclass(frozen=True)
class Observation:
    """One trial of a stage, as its learner sees it.

    ``target`` is the stage input of the wanted outcome, ``achieved`` that of
    the outcome (None if infeasible), ``h`` the stage's own h components as
    executed (after clipping to the box), ``error`` the stage's outcome error
    (None when the trial is infeasible or was not aimed).
    """

    kind: str
    target: np.ndarray
    achieved: np.ndarray | None
    h: np.ndarray
    error: float | None


class Learner(Protocol):
    """What a stage asks of its learner."""

    #: whether :meth:`predict` needs the box its output may take
    uses_box: bool
    #: whether :meth:`predict` takes ``feasible`` and answers only points that pass it
    solves_feasible: bool
    #: whether the learner learns from the stage's memory (and so cannot answer while it is empty)
    uses_memory: bool

    def predict(self, memory: Memory, u: np.ndarray, box: tuple[np.ndarray, np.ndarray] | None
                ) -> tuple[np.ndarray, dict]:
        """The stage's h components for input ``u``, and ``info`` with ``predicted_error``."""

    def observe(self, obs: Observation) -> None:
        """One more trial of the stage, in log order."""
