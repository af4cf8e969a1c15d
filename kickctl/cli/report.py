"""``kickctl report`` (one self-contained HTML page of a run or a sweep, :mod:`kickctl.report`) and
``kickctl export mlflow`` (:mod:`kickctl.export_mlflow`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import EXIT_FAILED, EXIT_USAGE, CliError, _errors, _out, _say, app


@app.command()
def report(
    target: Annotated[Path, typer.Argument(metavar="RUN|SWEEP", help="A run directory or a sweep folder.")],
    out: Annotated[Optional[Path], typer.Option("-o", "--out", help="HTML file to write (default: report.html inside RUN|SWEEP).")] = None,
) -> None:
    """One self-contained HTML report of a run or a sweep (figures and kicks inlined; opens from disk)."""
    from kickctl.report import write_report

    with _errors():
        path = write_report(target, out, log=_say)
        _out(f"report {path} ({path.stat().st_size / 1e6:.2f} MB)")


export_app = typer.Typer(no_args_is_help=True, help="Send runs and sweeps to other tools (MLflow).")
app.add_typer(export_app, name="export")


@export_app.command("mlflow")
def export_mlflow(
    target: Annotated[Path, typer.Argument(metavar="RUN|SWEEP", help="A run directory or a sweep folder.")],
    tracking_uri: Annotated[str, typer.Option("--tracking-uri", help="MLflow tracking server, e.g. http://127.0.0.1:5000.")],
    experiment: Annotated[str, typer.Option(help="MLflow experiment (made if absent).")] = "kickctl",
    json_out: Annotated[bool, typer.Option("--json", help="Print what was exported as JSON on stdout.")] = False,
) -> None:
    """Export to MLflow: a parent run per kickctl run, a nested run per episode (idempotent: again changes nothing)."""
    from kickctl.export_mlflow import MlflowMissing, MlflowUnavailable, export

    with _errors():
        try:
            done = export(target, tracking_uri, experiment)
        except MlflowUnavailable as e:  # a missing extra is bad set-up (2), a server that fails is a failure (1)
            raise CliError(str(e), EXIT_USAGE if isinstance(e, MlflowMissing) else EXIT_FAILED) from None
        if json_out:
            _out(json.dumps(done, indent=2))
        else:
            _out(f"exported {done['runs']} run(s) to {tracking_uri}, experiment {experiment!r}: "
                 f"{done['runs_created']} MLflow run(s) created, {done['metric_points']} metric point(s), "
                 f"{done['artifacts']} artifact(s) ({done['seconds']:.1f} s)")
