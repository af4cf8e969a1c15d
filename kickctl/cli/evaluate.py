"""``kickctl evaluate``: each episode's learned model kicked with its memory frozen, or with ``--at``
its learning curve; the evaluation is :func:`kickctl.evaluate` (:mod:`kickctl.api`), here only printed."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import _errors, _say, app
from kickctl.cli.options import JsonResult
from kickctl.cli.tables import _print_curves, _print_evaluations


@app.command()
def evaluate(
    run_dir: Annotated[Path, typer.Argument(metavar="RUN", help="A run directory.")],
    conditions: Annotated[Optional[int], typer.Option(min=1, max=100_000, help="Number of test conditions (default: the regimen's).")] = None,
    grid: Annotated[bool, typer.Option("--grid", help="Goal points on a grid instead of random.")] = False,
    seed: Annotated[Optional[int], typer.Option(help="Seed of the test conditions (default: the regimen's).")] = None,
    at: Annotated[Optional[str], typer.Option(help="Anytime evaluation: the model after its first T1,T2,... trials "
                                                   "(e.g. 10,25,50,100,200,400), written to each episode's curve.json.")] = None,
    json_out: JsonResult = False,
) -> None:
    """Kick with each episode's learned model, memory frozen, over the full range of conditions.

    With --at, the model as it stood after its first t trials (demonstrations
    included) for each t, under the same conditions: each episode's learning curve.
    """
    from kickctl import api

    with _errors():
        ev = api.evaluate(run_dir, conditions=conditions, grid=grid, seed=seed, at=at, figures=True, log=_say)
        if ev.at is not None:
            _print_curves(ev.run, ev.at, ev.episodes, json_out)
        else:
            _print_evaluations(ev.run, ev.episodes, ev.figures, json_out)
