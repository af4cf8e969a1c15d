"""One kick of an episode, for the goal loops (:mod:`kickctl.training.episode`) and the peers
(:mod:`kickctl.training.rl`) alike: a replayed trial's logged outcome served (or, asked to, the logged
trial run again), else the backend's kick; a stop request before or during the kick ends the episode."""

from __future__ import annotations

from typing import Callable

import numpy as np

from kickctl.backends.contract import Backend, TrialOutcome
from kickctl.stopping import StopRequested

__all__ = ["Interrupted", "kick"]


class Interrupted(Exception):
    """A stop request (Ctrl-C, SIGTERM, ``should_stop``) seen before or during a kick: the episode ends
    ``interrupted``, every trial before it logged."""


def kick(backend: Backend, x0, h, noise_seed: list[int], *, logged=None, rerun: bool = False,
         should_stop: Callable[[], bool] | None = None) -> TrialOutcome:
    """The outcome of kicking ``h`` at ``x0`` with the noise of ``noise_seed``.

    ``logged``, the trial's record when it is replayed: its outcome is served, or with ``rerun`` its
    ``(x0, h)`` kicked again with its own noise seed (so that the outcome too is checked). Otherwise a
    true ``should_stop()`` or a signal while the backend waits (a hardware cell) raises
    :class:`Interrupted`.
    """
    if logged is not None:
        if rerun:
            return backend.trial(logged.x0, logged.h, np.random.default_rng(list(logged.noise_seed)))
        return logged.trial_outcome()
    if should_stop is not None and should_stop():
        raise Interrupted()
    try:
        return backend.trial(x0, h, np.random.default_rng(noise_seed))
    except StopRequested:
        raise Interrupted() from None
