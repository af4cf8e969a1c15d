"""The options that ``train`` and ``sweep`` (and some others) share, each declared once.

An alias is a parameter's type and its :func:`typer.Option`; a command takes it by naming its
parameter as the option (``jobs: Jobs = None`` is ``--jobs``). Where the help says what the
option is of (a run or a sweep), a small function gives the alias for that word.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

__all__ = ["Jobs", "Executor", "Address", "Sets", "JsonResult", "Mlflow", "Fsync", "backend_option", "out_option",
           "name_option"]

Jobs = Annotated[Optional[int], typer.Option(min=1, help="Episodes at once (results do not depend on it); default 1, with --executor ray the CPUs of the instance or cluster.")]
Executor = Annotated[str, typer.Option(help="local (this machine) | ray (a Ray cluster, see --address).")]
Address = Annotated[Optional[str], typer.Option(help="Ray cluster to attach to (default: RAY_ADDRESS, else a local instance).")]
#: ``--set``, as train, validate and decompose take it (a sweep's applies to every cell: its own help)
Sets = Annotated[Optional[list[str]], typer.Option("--set", help="Override: dotted.key=YAML value (repeatable).")]
JsonResult = Annotated[bool, typer.Option("--json", help="Print the result as JSON on stdout.")]
Mlflow = Annotated[Optional[str], typer.Option("--mlflow", metavar="URI", help="Also log to this MLflow tracking server as it goes (as kickctl export mlflow; experiment: MLFLOW_EXPERIMENT_NAME, else kickctl).")]
Fsync = Annotated[bool, typer.Option(hidden=True, help="fsync trials.jsonl after every trial.")]


def backend_option(whose: str):
    """``--backend``; ``whose``: where the default comes from ("the regimen's", "each regimen's")."""
    return Annotated[Optional[str], typer.Option(help=f"pybullet | analytic | hardware (default: {whose}).")]


def out_option(holds: str):
    """``--out``, the folder that holds ``holds`` ("runs", "sweeps")."""
    return Annotated[Path, typer.Option(help=f"Folder that holds {holds}.")]


def name_option(what: str):
    """``--name`` of a ``what`` ("Run", "Sweep")."""
    return Annotated[Optional[str], typer.Option(help=f"{what} name (default: timestamp + random suffix).")]
