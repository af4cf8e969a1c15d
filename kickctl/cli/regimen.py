"""The regimen file's commands: ``kickctl validate`` (read and check one, :func:`kickctl.regimen.resolve_regimen`)
and ``kickctl schema`` (its JSON Schema, for editors: :mod:`kickctl.regimen.editor_schema`)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import CliError, _errors, _out, _say, app
from kickctl.cli.options import Sets
from kickctl.regimen import check_against_backend, dump_regimen, resolve_regimen


@app.command()
def validate(
    regimen: Annotated[Path, typer.Argument(help="Regimen YAML file.")],
    set_: Sets = None,
    show: Annotated[bool, typer.Option("--show", help="Print the resolved regimen (YAML).")] = False,
) -> None:
    """Check a regimen file against the schema, its task and its backend (every check train runs before
    a trial); exit 2 with file:line:col messages if bad."""
    with _errors():
        resolved = resolve_regimen(regimen, list(set_ or []))
        reg = resolved.regimen
        _check_backend(resolved)
        if show:
            _out(dump_regimen(resolved).rstrip())
        else:
            _out(f"ok {regimen}: task {reg.task}, {len(reg.stages)} stage(s) "
                 f"({', '.join(s.name for s in reg.stages)}), budget {reg.budget}, backend {reg.backend}")


def _check_backend(resolved) -> None:
    """The checks ``kickctl train`` runs against the regimen's backend before any trial
    (:func:`kickctl.regimen.check_against_backend`: its reach, h components, demonstrations),
    on the backend built as train builds it but not connected to anything (a hardware bridge is
    the cell's business, not the file's): building one costs well under a second."""
    from kickctl.training import BackendSpec, build_backend

    be = build_backend(BackendSpec.of(resolved.regimen))
    try:
        check_against_backend(resolved, be)
    finally:
        be.close()


@app.command()
def schema(
    out: Annotated[Optional[Path], typer.Option("-o", "--out", help="Write the schema to this file (default: stdout).")] = None,
) -> None:
    """Write the JSON Schema of a regimen file, for editors (first line of a regimen:
    ``# yaml-language-server: $schema=regimen.schema.json``; see docs/regimens.md)."""
    from kickctl.regimen.editor_schema import schema_text

    with _errors():
        text = schema_text()
        if out is None:
            sys.stdout.write(text)
            return
        if out.is_dir():
            raise CliError(f"-o {out}: is a folder; expected a file to write the schema to")
        try:
            out.write_text(text)
        except OSError as e:
            raise CliError(f"cannot write {out}: {e.strerror or e}") from None
        _say(f"wrote {out}")
