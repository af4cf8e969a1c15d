"""kickctl from Python: train, resume, evaluate, sweep and compare, as the command line does them.

Each function takes the options of its command as keyword arguments, checks them as the command
does, writes the same files, and returns what a program can use instead of printing it::

    import kickctl

    trained = kickctl.train("regimens/stand-kick.yaml", backend="analytic", seed=17, episodes=2,
                            sets=["budget=40"], out="runs", name="mine")
    trained.status                        # "completed" | "failed" | "interrupted"
    trained.summaries[0]["trials_total"]  # each episode's summary.json
    table = kickctl.evaluate(trained.run, conditions=50)
    table.episodes[0]["mean_error"]       # each episode's evaluation.json
    kickctl.compare(trained.run, "runs/other").rows

========================  ===================================  ==============================
function                  as                                   returns
========================  ===================================  ==============================
:func:`train`             ``kickctl train REGIMEN``            :class:`TrainResult`
:func:`resume`            ``kickctl train/sweep --resume``     :class:`TrainResult` or
                                                               :class:`SweepResult`
:func:`evaluate`          ``kickctl evaluate RUN``             :class:`Evaluation`
:func:`sweep`             ``kickctl sweep REGIMEN...``         :class:`SweepResult`
:func:`compare`           ``kickctl compare-runs RUN...``      :class:`Comparison`
========================  ===================================  ==============================

:func:`resume_run` and :func:`resume_sweep` are :func:`resume` for the one kind of folder each (what
``kickctl train --resume`` and ``kickctl sweep --resume`` call); :func:`dry_run` and :func:`sweep_plan`
are ``--dry-run``'s.

Input refused before anything is written raises :class:`UsageError` (the CLI's exit 2, or 1 where
``failed``), :class:`kickctl.regimen.RegimenError` (every problem of a regimen, file:line:col),
:class:`kickctl.runs.RunError` (a run or sweep folder that is not one, damaged or busy) or
:class:`kickctl.training.BackendError` (a backend that cannot be built here). Nothing here prints
or exits: ``log`` receives the lines the CLI writes on stderr, ``progress(kind, key, payload)``
the run engine's events (:data:`kickctl.training.Progress`).

``should_stop`` is polled between trials; a :class:`kickctl.training.StopFlag` given there is
entered around the training itself, so SIGINT and SIGTERM stop it after the trial under way
(the run is kept, and :func:`resume` continues it).
"""


from kickctl.api.checks import UsageError
from kickctl.api.results import Comparison, Evaluation, compare, evaluate
from kickctl.api.sweeps import SweepResult, resume, resume_sweep, sweep, sweep_plan
from kickctl.api.training import TrainResult, dry_run, resume_run, train

__all__ = ["train", "resume", "evaluate", "sweep", "compare", "resume_run", "resume_sweep", "dry_run", "sweep_plan",
           "UsageError", "TrainResult", "SweepResult", "Evaluation", "Comparison"]
