"""The kickctl command line: train, sweep, evaluate, compare-runs, report, export, validate, schema,
decompose, replay, bridge, study.

Results (and ``--json``) go to stdout; progress, warnings and errors to stderr.
Exit codes: 0 success, 1 a run failed, 2 bad usage or bad input, 130 interrupted.
The CLI only checks arguments, calls the library and prints: runs are trained by
:mod:`kickctl.training` (with the executors of :mod:`kickctl.executors`), grids of
runs by :mod:`kickctl.sweeps`, the learning is in :mod:`kickctl.learning`, the
evaluation in :mod:`kickctl.evaluation`, the run directories in :mod:`kickctl.runs`.

One module per command or command group, each registering its commands on :data:`app`
(:mod:`~kickctl.cli.common`); the options several commands share are declared once in
:mod:`~kickctl.cli.options`, the progress display is :mod:`~kickctl.cli.progress` and what the
commands print :mod:`~kickctl.cli.tables`:

=================  ==========================================
``train``          :mod:`kickctl.cli.train`
``sweep``          :mod:`kickctl.cli.sweep`
``evaluate``       :mod:`kickctl.cli.evaluate`
``compare-runs``   :mod:`kickctl.cli.compare`
``report``,        :mod:`kickctl.cli.report`
``export mlflow``
``validate``,      :mod:`kickctl.cli.regimen`
``schema``
``decompose``      :mod:`kickctl.cli.decompose`
``replay``         :mod:`kickctl.cli.replay`
``bridge``         :mod:`kickctl.cli.bridge`
``study``          :mod:`kickctl.cli.study`
=================  ==========================================
"""

from __future__ import annotations

import os
import signal
import sys
import threading

# the command modules register their commands on app as they are imported, in the order --help lists them
from kickctl.cli import train, sweep, evaluate, compare, report, regimen, decompose, replay, bridge, study  # noqa: F401,E401
from kickctl.cli.common import (EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OF_STATUS, EXIT_OK, EXIT_USAGE, STOP_ASKED, CliError,
                                _say, app, reflow_help)
from kickctl.cli.progress import Reporter, SweepReporter

reflow_help(app)  # every command registered: their --help paragraphs wrap to the terminal

__all__ = ["app", "main", "CliError", "Reporter", "SweepReporter", "EXIT_OK", "EXIT_FAILED", "EXIT_USAGE",
           "EXIT_INTERRUPTED", "EXIT_OF_STATUS"]


def main() -> None:
    """Entry point of the ``kickctl`` script."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _interrupt)
    try:
        app()
    except KeyboardInterrupt:
        _say("interrupted")
        sys.exit(EXIT_INTERRUPTED)
    finally:
        if STOP_ASKED.is_set() and threading.current_thread() is threading.main_thread():
            # the stopped command is over: the interpreter's shut-down gives SIGINT back to the system's
            # default, under which a last Ctrl-C would kill the process by the signal (exit -2); ignored, it
            # exits with the command's code
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _interrupt(signum, frame) -> None:
    """SIGINT outside a command's stop flag. Before any stop was asked: KeyboardInterrupt, as ever. After
    one (a second Ctrl-C that lands once the stopped command's flag is gone, while it says what finished
    or the interpreter shuts down, its files already written): exit at once with 130, the output flushed,
    where the KeyboardInterrupt could escape the command's own handling and kill the process by the
    signal (exit -2) with nothing said."""
    if not STOP_ASKED.is_set():
        raise KeyboardInterrupt
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, RuntimeError):  # closed, or the write it interrupted is its own
            pass
    os._exit(EXIT_INTERRUPTED)
