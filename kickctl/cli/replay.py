"""``kickctl replay``: one logged trial executed again on its backend (on a hardware run, the robot
moves: ``--on-cell``), its outcome beside the logged one."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import EXIT_FAILED, CliError, _backend, _errors, app
from kickctl.cli.tables import _print_replay
from kickctl.io import jsonable
from kickctl.record import compact_outcome
from kickctl.regimen import resolve_regimen
from kickctl.runs import Run
from kickctl.training import BackendSpec, stdout_to_stderr


def _compact(outcome) -> dict:
    """The outcome exactly as the trial log records it (after a JSON round trip)."""
    return json.loads(json.dumps(jsonable(compact_outcome(outcome))))


def _differences(a, b, path: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _differences(a.get(k), b.get(k), f"{path}.{k}" if path else k)
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        out = []
        for j, (x, y) in enumerate(zip(a, b)):
            out += _differences(x, y, f"{path}[{j}]")
        return out
    return [] if a == b else [path or "."]


@app.command()
def replay(
    run_dir: Annotated[Path, typer.Argument(metavar="RUN", help="A run directory.")],
    trial: Annotated[int, typer.Option(min=0, help="Trial index within the episode.")],
    episode: Annotated[int, typer.Option(min=0, help="Episode index.")] = 0,
    render: Annotated[Optional[Path], typer.Option(help="Also render the kick to this GIF file.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print logged, replayed and identical as JSON.")] = False,
    on_cell: Annotated[bool, typer.Option("--on-cell", help="A hardware run: really kick again on the robot cell (without it, replay refuses: it would move the robot).")] = False,
) -> None:
    """Re-execute one logged trial on its backend and show the replayed outcome beside the logged one.

    On a hardware run this MOVES THE ROBOT (the kick is executed on the cell again), so it
    needs --on-cell; a cell's outcome carries its own tracker noise, so it is not expected to
    be identical (exit 0 either way). On a simulator it must be identical (exit 1 if not).
    """
    import numpy as np

    from kickctl.backends.contract import Renderer

    with _errors():
        run = Run.open(run_dir)
        if not 0 <= episode < run.episodes():
            raise CliError(f"run {run.path} has episodes 0..{run.episodes() - 1} (got --episode {episode})")
        records = run.trials(episode)
        rec = next((r for r in records if r.trial == trial), None)
        if rec is None:
            raise CliError(f"episode {episode} of {run.path} has trials 0..{len(records) - 1} (got --trial {trial})")
        reg = resolve_regimen(run.regimen_yaml).regimen
        on_hardware = reg.backend == "hardware"
        if on_hardware and not on_cell:
            raise CliError(f"run {run.path} is a hardware run: replaying trial {trial} executes the kick on the "
                           "robot cell again (the robot moves); give --on-cell to do that")
        if on_cell and not on_hardware:
            raise CliError(f"--on-cell is for hardware runs; run {run.path} is on the {reg.backend} backend")
        be = _backend(BackendSpec.of(reg))
        try:
            if render is not None and not isinstance(be, Renderer):
                raise CliError(f"the {reg.backend} backend cannot render (no render method); drop --render")
            x0, h = rec.x0, rec.h
            outcome = be.trial(x0, h, np.random.default_rng(list(rec.noise_seed)))
            replayed = _compact(outcome)
            gif = None
            if render is not None:
                with stdout_to_stderr():
                    be.render(x0, h, str(render))
                gif = str(render)
        finally:
            be.close()
        diffs = _differences(rec.outcome, replayed)
        _print_replay(run, episode, rec, reg.backend, replayed, diffs, gif, on_hardware, json_out)
        if diffs and not on_hardware:
            raise typer.Exit(EXIT_FAILED)
