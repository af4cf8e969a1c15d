"""What every command shares: the Typer app, the exit codes, stdout and stderr, the mapping of the
library's errors to exit codes, and the ``--mlflow`` and stop-flag set-up.

The names with a leading underscore are this package's own helpers (the command modules use them),
not kickctl's API.
"""

from __future__ import annotations

import sys
import threading
from contextlib import contextmanager

import typer

from kickctl.api.checks import UsageError, check_backend_name, checked_backend, learners_available
from kickctl.regimen import RegimenError
from kickctl.runs import RunError
from kickctl.training import BackendError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
    help="Learn kicking skills from a few hundred trials: train regimens, evaluate, compare runs.",
)

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_OF_STATUS = {"completed": EXIT_OK, "failed": EXIT_FAILED, "interrupted": EXIT_INTERRUPTED}


def help_text(doc: str | None) -> str | None:
    """A command's docstring as its ``--help`` shows it: each paragraph one line (Typer keeps the
    docstring's line breaks in every paragraph after the first, so a sentence broke where the source
    did), and ``literal`` for ````literal```` (reST markup means nothing in a terminal)."""
    import inspect
    import re

    if doc is None:
        return None
    paragraphs = inspect.cleandoc(doc).split("\n\n")
    return "\n\n".join(re.sub(r"``([^`]+)``", r"\1", " ".join(p.split())) for p in paragraphs)


def reflow_help(typer_app) -> None:
    """Set every command's help (of ``typer_app`` and its groups) from its docstring by :func:`help_text`."""
    for cmd in typer_app.registered_commands:
        if cmd.help is None and cmd.callback is not None:
            cmd.help = help_text(cmd.callback.__doc__)
    for group in typer_app.registered_groups:
        reflow_help(group.typer_instance)


class CliError(UsageError):
    """An error to report on stderr (one line, no traceback) with an exit code: the API's
    :class:`~kickctl.api.UsageError` with the code said outright."""

    def __init__(self, message: str, code: int = EXIT_USAGE):
        super().__init__(message, failed=code == EXIT_FAILED)
        self.code = code


def _stderr_console():
    from rich.console import Console

    return Console(stderr=True, highlight=False)


def _say(msg: str) -> None:
    """One plain line on stderr (messages can hold brackets: no Rich markup here)."""
    sys.stderr.write(msg.rstrip("\n") + "\n")
    sys.stderr.flush()


def _out(msg: str = "") -> None:
    sys.stdout.write(msg + "\n")
    sys.stdout.flush()


@contextmanager
def _errors():
    """Turn the project's own errors into a message on stderr and an exit code."""
    try:
        yield
    except RegimenError as e:
        for issue in e.issues:  # file:line:col field.path: message, as compilers print, for editors to jump to
            _say(str(issue))
        raise typer.Exit(EXIT_USAGE) from None
    except RunError as e:
        _say(f"error: {e}")
        raise typer.Exit(EXIT_USAGE) from None
    except BackendError as e:
        _say(f"error: {e}")
        raise typer.Exit(EXIT_USAGE if e.usage else EXIT_FAILED) from None
    except UsageError as e:  # CliError too
        _say(f"error: {e}")
        raise typer.Exit(getattr(e, "code", EXIT_FAILED if e.failed else EXIT_USAGE)) from None


#: the checks the commands share with the Python API (:mod:`kickctl.api`), which raises UsageError
_backend, _check_backend_flag, _learners_available = checked_backend, check_backend_name, learners_available


#: set when a signal has asked this command to stop (its stop flag's first signal): a Ctrl-C after the
#: flag is gone, as the stopped command says what finished, exits at once (kickctl.cli.main's handler)
STOP_ASKED = threading.Event()


def _stop_flag():
    from kickctl.training import StopFlag

    def told(name: str) -> None:
        STOP_ASKED.set()
        _say(f"{name}: stopping (a trial under way is finished and logged first; the run is kept; --resume "
             "continues it)")

    return StopFlag(on_signal=told)


def _live_mlflow(uri: str | None):
    """``--mlflow URI``: a :class:`~kickctl.export_mlflow.LiveExport`, checked before any trial (exit 1)."""
    if uri is None:
        return None
    from kickctl.export_mlflow import LiveExport, MlflowMissing, MlflowUnavailable

    try:
        return LiveExport(uri, warn=_say)
    except MlflowUnavailable as e:  # a missing extra is bad set-up (2), a server that fails is a failure (1)
        raise CliError(str(e), EXIT_USAGE if isinstance(e, MlflowMissing) else EXIT_FAILED) from None
