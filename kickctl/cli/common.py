"""What every command shares: the Typer app, the exit codes, stdout and stderr, and the checks of the
flags several commands take (``--backend``, ``--executor``/``--jobs``/``--address``, ``--mlflow``).

The names with a leading underscore are this package's own helpers (the command modules use them),
not kickctl's API.
"""

from __future__ import annotations

import sys
from contextlib import contextmanager

import typer

from kickctl.regimen import RegimenError
from kickctl.runs import RunError
from kickctl.training import BackendError, BackendSpec, build_backend

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
    help="Learn kicking skills from a few hundred trials: train regimens, evaluate, compare runs.",
)

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_OF_STATUS = {"completed": EXIT_OK, "failed": EXIT_FAILED, "interrupted": EXIT_INTERRUPTED}


class CliError(Exception):
    """An error to report on stderr (one line, no traceback) with an exit code."""

    def __init__(self, message: str, code: int = EXIT_USAGE):
        super().__init__(message)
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
    except CliError as e:
        _say(f"error: {e}")
        raise typer.Exit(e.code) from None


def _backend(spec: BackendSpec):
    """The backend ``spec`` names; a bridge that wants a token we lack (or refuses ours) fails
    here, within seconds and before anything is written, instead of being retried for ever."""
    be = build_backend(spec)
    preflight = getattr(be, "preflight", None)
    if preflight is not None:
        try:
            preflight()  # unreachable is fine: the run waits for the bridge (a signal stops it)
        except ValueError as e:  # BridgeAuthError: a missing or wrong token
            be.close()
            raise CliError(str(e)) from None
    return be


def _executor(name: str, jobs: int | None, address: str | None, backend_names):
    """The executor for ``--executor``/``--jobs``/``--address`` (checked against the backends it will run).

    ``jobs`` None: one episode at a time locally; with Ray, as many as the instance or cluster has CPUs.
    """
    from kickctl.executors import EXECUTORS, make_executor

    if name not in EXECUTORS:
        raise CliError(f"--executor must be one of {', '.join(EXECUTORS)} (got {name!r})")
    if address is not None and name != "ray":
        raise CliError("--address is for --executor ray (a Ray cluster to attach to)")
    if "hardware" in backend_names and (name == "ray" or (jobs or 1) > 1):
        raise CliError("the hardware backend drives one robot, which kicks one ball at a time: "
                       "use --executor local --jobs 1")
    if name == "ray":
        import os

        from kickctl.executors import probe_ray_address

        where = address or os.environ.get("RAY_ADDRESS") or None
        if where is not None:  # a dead cluster fails here, in seconds, before any run or sweep is made
            try:
                probe_ray_address(where)
            except ValueError as e:
                raise CliError(str(e) + ("" if address else " (from $RAY_ADDRESS)")) from None
    try:
        return make_executor(name, jobs=jobs or (1 if name == "local" else 0), address=address)
    except ImportError as e:
        raise CliError(str(e), EXIT_FAILED) from None


def _check_backend_flag(backend: str | None) -> None:
    """``--backend NAME`` named in its own words (not as the ``--set backend`` it becomes)."""
    from kickctl.backends import BACKENDS

    if backend is not None and backend not in BACKENDS:
        names = ["pybullet"] + [b for b in BACKENDS if b != "pybullet"]  # the default first, as --help has it
        raise CliError(f"--backend must be one of {', '.join(names)} (got {backend!r})")


def _learners_available(reg) -> None:
    """Exit 1 with one line if a learner the regimen asks for needs a package this machine lacks
    (the regimen is right; the environment lacks an optional extra, as for a backend not installed)."""
    from kickctl.learning.learners import check_available

    try:
        check_available(reg)
    except ImportError as e:
        raise CliError(str(e), EXIT_FAILED) from None


def _stop_flag():
    from kickctl.training import StopFlag

    return StopFlag(on_signal=lambda name: _say(
        f"{name}: stopping (a trial under way is finished and logged first; the run is kept; --resume continues it)"))


def _live_mlflow(uri: str | None):
    """``--mlflow URI``: a :class:`~kickctl.export_mlflow.LiveExport`, checked before any trial (exit 1)."""
    if uri is None:
        return None
    from kickctl.export_mlflow import LiveExport, MlflowUnavailable

    try:
        return LiveExport(uri, warn=_say)
    except MlflowUnavailable as e:
        raise CliError(str(e), EXIT_FAILED) from None
