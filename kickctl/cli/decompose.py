"""``kickctl decompose``: probe a task, measure its sensitivities and write the staged regimen found from
them; the probes and the analysis are :mod:`kickctl.decompose`'s."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import CliError, _backend, _check_backend_flag, _errors, _out, app
from kickctl.cli.options import Sets
from kickctl.io import jsonable
from kickctl.regimen import check_against_backend, resolve_regimen
from kickctl.regimen.editor_schema import schema_line_for
from kickctl.training import BackendSpec


@app.command()
def decompose(
    regimen: Annotated[Path, typer.Argument(help="Regimen YAML file: task, backend, demonstrations, learner, "
                                                  "the goal and the practice settings to keep.")],
    out: Annotated[Path, typer.Option("-o", "--out", help="Where to write the staged regimen (YAML).")],
    probes: Annotated[Optional[int], typer.Option("--probes", help="Probe trials after the first stage's "
                                                                   "demonstrations (default 10 per dimension of "
                                                                   "the condition space: rolling 40, stand 20).")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the probes' conditions, perturbations and noise.")] = 0,
    backend: Annotated[Optional[str], typer.Option("--backend", help="Backend (default: the regimen's).")] = None,
    set_: Sets = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the analysis as JSON.")] = False,
) -> None:
    """Probe the task, measure its sensitivities and write a staged regimen found from them (docs/decomposition.md)."""
    from kickctl import decompose as dec_mod

    with _errors():
        if probes is not None and probes < 0:
            raise CliError(f"--probes must be >= 0 (got {probes})")
        if out.exists() and out.is_dir():
            raise CliError(f"-o {out}: is a folder; expected a file to write the regimen to")
        _check_backend_flag(backend)
        overrides = list(set_ or []) + ([f"backend={backend}"] if backend else [])
        resolved = resolve_regimen(regimen, overrides)
        reg = resolved.regimen
        n = dec_mod.default_probes(reg) if probes is None else probes
        be = _backend(BackendSpec.of(reg))
        try:
            check_against_backend(resolved, be)
            try:
                result = dec_mod.decompose(reg, be, n, seed)
            except ValueError as e:
                raise CliError(f"{regimen}: {e}") from None
        finally:
            be.close()
        command = " ".join(["kickctl decompose", str(regimen), "--probes", str(n), "--seed", str(seed)]
                           + ([f"--backend {backend}"] if backend else []) + [f"--set {x}" for x in set_ or []]
                           + ["-o", str(out)])
        text = dec_mod.write_regimen(result, source=str(regimen), command=command)
        line = schema_line_for(out)
        if line is not None:   # beside the schema (regimens/): name it, as every shipped regimen does
            text = f"{line}\n{text}"
        try:
            out.write_text(text)
        except OSError as e:
            raise CliError(f"cannot write {out}: {e.strerror or e}") from None
        summary = dec_mod.summary(result)
        if json_out:
            _out(json.dumps(jsonable({**summary, "out": str(out)}), indent=1))
        else:
            for line in dec_mod.format_summary(summary):
                _out(line)
            _out(f"wrote {out}")
