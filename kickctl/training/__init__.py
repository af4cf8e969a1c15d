"""The run engine: start, resume and run the episodes of runs.

``kickctl train`` and ``kickctl sweep`` are argument checks and printing on top
of this module; the studies (:mod:`kickctl.studies`) call it through :mod:`kickctl.study`. Nothing here parses a
command line or prints.

The unit of work is one *episode* of one run (:class:`EpisodeJob`): learning
inside an episode is sequential, episodes are independent trainings from
scratch. An executor (:mod:`kickctl.executors`) runs a list of jobs, in this
process, in a pool of local worker processes or on a Ray cluster; whichever it
is, an episode's trials depend only on its regimen, its seed and its backend,
so the trial logs are the same bit for bit.

A run's lifecycle::

    init = prepare_init(other_run, resolved, backend, episodes=n)   # only for --init-from
    run = create_run(resolved, out=..., episodes=n, init=init, ...)  # or: prepared = prepare_resume(path)
    result = train_run(run, resolved.regimen, executor=..., progress=..., should_stop=...)

A run made with :func:`prepare_init` (``kickctl train --init-from RUN``) starts
every episode from what the other run's matching episode (or its episode 0)
learned (:meth:`kickctl.evaluation.Carried.prior`, given to
:func:`kickctl.training.episode.train_episode` as ``prior``):

* a first stage learned by a Gaussian process takes that episode's trials as
  experiences of another world (:class:`kickctl.learning.stages.CarriedExperiences`):
  the model gets a source input whose length scale the likelihood fits, so the
  carried outcomes count as far as the new world's agree with them;
* an LWR first stage freezes the episode's model as a prior and learns where
  to aim it. Its memory cannot carry the experiences themselves: once the
  goal has moved the same ``(x0, h)`` lands elsewhere, and carried and new
  experiences would contradict each other in every neighbourhood, for good.

The carried log is copied into the run (``init/``, its sha256 in ``run.json``),
so resuming and evaluating the run rebuild the model exactly as it was
trained, without the other run.

The package in three parts, every name served here too:

* :mod:`~kickctl.training.lifecycle`: a run directory created, resumed (planned and taken over),
  its episodes' and its own end written;
* :mod:`~kickctl.training.jobs`: the units of work (an episode, an evaluation) and what a worker
  builds its backend from;
* :mod:`~kickctl.training.engine`: the orchestration (train runs, evaluate episodes) and the stop flag.

Under them, one episode on one backend, imported where it runs (a worker loads it with its
first job): :mod:`~kickctl.training.episode` (:func:`~kickctl.training.episode.train_episode`,
the state machine), with its demonstrations (:mod:`~kickctl.training.demonstrations`), fresh
goals (:mod:`~kickctl.training.goals`) and stop rules (:mod:`~kickctl.training.stop_rules`).
"""

from kickctl.training.engine import (Progress, StopFlag, dry_run, evaluate_jobs, run_jobs, train_run,
                                     train_runs)
from kickctl.training.jobs import (BackendError, BackendSpec, EpisodeJob, EvaluationJob, build_backend,
                                   episode_jobs, evaluate_job, evaluation_jobs, run_episode, seeds_for,
                                   stdout_to_stderr, stream_episode)
from kickctl.training.lifecycle import (InitFrom, Resumption, TrainPlan, TrainResult, create_run, finish_episode,
                                        finish_run, plan_new, plan_resume, prepare_init, prepare_resume,
                                        run_status, take_over)

__all__ = [
    "BackendSpec", "BackendError", "EpisodeJob", "EvaluationJob", "InitFrom", "Progress", "Resumption", "StopFlag",
    "TrainResult", "build_backend", "create_run", "prepare_init", "prepare_resume", "take_over", "episode_jobs",
    "run_jobs",
    "train_run", "train_runs", "run_episode", "stream_episode", "finish_episode", "run_status", "evaluation_jobs",
    "evaluate_job", "evaluate_jobs", "dry_run", "stdout_to_stderr", "seeds_for",
    "finish_run", "TrainPlan", "plan_new", "plan_resume",
]
