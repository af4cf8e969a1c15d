"""What an episode returns, whichever kind of learner trained it (:mod:`kickctl.training.episode`,
:mod:`kickctl.training.rl`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["EpisodeResult"]


@dataclass
class EpisodeResult:
    """What :func:`train_episode` returns: how the episode ended, its counts and its model.

    ``status`` is ``"completed"`` (every stage ran to its end), ``"not_converged"`` (a stage or the
    episode ran out of budget, or had nothing to learn from) or ``"interrupted"`` (``should_stop``);
    ``stages`` holds one dict per stage reached (its status, reason and counts); ``model`` is the
    trained model; :meth:`summary` is all but the model, as an episode's ``summary.json`` holds it.
    """

    status: str  # "completed" | "not_converged" | "interrupted"
    converged: bool
    trials_total: int
    trials_by_stage: dict[str, int]
    demonstrations: int
    stages: list[dict]
    wall_time: float
    model: Any  # the trained model: a TrainedModel, or a peer's PeerModel (kickctl.learning.peer_policy)
    demonstrations_by_stage: dict[str, int] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "converged": self.converged,
            "trials_total": self.trials_total,
            "trials_by_stage": self.trials_by_stage,
            "demonstrations": self.demonstrations,
            "demonstrations_by_stage": self.demonstrations_by_stage,
            "stages": self.stages,
            "wall_time": self.wall_time,
        }
