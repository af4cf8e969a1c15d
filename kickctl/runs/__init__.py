"""Run directories: the on-disk record of a training run.

Layout::

    DIR/NAME/
      regimen.yaml        the resolved regimen (after extends and --set)
      run.json            status, seed entropy, argv, versions, git, host, times, backend
      lock                process id and host of the process running it (removed at the end)
      summary.json        run-level summary (one small file per run, for comparisons)
      episodes/000/
        trials.jsonl      one JSON object per executed trial, appended, flushed, fsynced
        summary.json      the episode's status, trial counts, demonstrations, wall time
        evaluation.json   after ``kickctl evaluate``: the evaluation the regimen asks for
        evaluation-MODE-nN-seedS.json  any other evaluation (``kickctl evaluate --grid``, ``--conditions``,
                          ``--seed``), kept beside it: never replacing it
        curve.json        after ``kickctl evaluate --at T1,T2,...``: the model after its first t trials, evaluated
      figures/            plots
      init/               a run made with ``--init-from``: what it carried over
        regimen.yaml      the other run's resolved regimen
        episodes/NNN.jsonl  the trial log of the other run's episode that episode NNN starts from

Every JSON file except ``trials.jsonl`` is written atomically (a temporary file
in the same folder, then :func:`os.replace`). ``trials.jsonl`` is append-only;
its reader tolerates a truncated last line (a process killed mid-write) and,
when a run is resumed, cuts that partial line away before appending.

A run's ``run.json`` says ``running`` while its process holds the lock; when
the process is gone without writing a final status the run reads as
``crashed`` (:meth:`Run.status`), and its stale lock can be taken over
(:meth:`Run.acquire`, under ``lock.takeover``: one process at a time).

The package's modules, each one thing, every public name served here:
:mod:`~kickctl.runs.atomic` (files that appear whole, with the umask's mode),
:mod:`~kickctl.runs.trial_log` (``trials.jsonl``), :mod:`~kickctl.runs.provenance`
(versions, git, :func:`machine_fingerprint`), :mod:`~kickctl.runs.lock` (pid liveness,
the lock and its takeover), :mod:`~kickctl.runs.run` (:class:`Run`, folder naming),
:mod:`~kickctl.runs.sweep` (a sweep folder's ``sweep.json``: :class:`Sweep`, :func:`open_sweep`) and
:mod:`~kickctl.runs.errors` (:class:`RunError`).

Damage is refused, never repaired: a ``run.json`` that is not a JSON object
with a valid ``status`` and ``episodes``, a summary that is not a JSON object,
or a trial log with an invalid complete line raises :class:`RunError` naming
the file, and nothing is written.
"""

from kickctl.runs.atomic import create_file, read_json, write_json_atomic, write_text_atomic
from kickctl.runs.errors import RunError
from kickctl.runs.lock import RunLock, pid_alive
from kickctl.runs.provenance import git_state, machine_fingerprint, now_iso, versions
from kickctl.runs.run import (EPISODE_DONE, EVALUATION_JSON, FINAL_STATUSES, Run, evaluation_file, evaluation_label,
                              make_dir, validate_name)
from kickctl.runs.sweep import SWEEP_JSON, Sweep, open_sweep
from kickctl.runs.trial_log import TrialLog, read_log, read_trials, read_trials_checked

__all__ = [
    "FINAL_STATUSES", "EPISODE_DONE", "Run", "RunError", "RunLock", "TrialLog", "read_json", "read_trials",
    "read_log", "read_trials_checked", "write_json_atomic", "write_text_atomic", "create_file", "validate_name",
    "make_dir", "pid_alive", "versions", "git_state", "machine_fingerprint", "now_iso",
    "EVALUATION_JSON", "evaluation_file", "evaluation_label", "SWEEP_JSON", "Sweep", "open_sweep",
]
