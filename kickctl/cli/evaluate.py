"""``kickctl evaluate``: each episode's learned model kicked with its memory frozen, or with ``--at``
its learning curve; the evaluation is :func:`kickctl.evaluate` (:mod:`kickctl.api`), here only printed."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import EXIT_INTERRUPTED, _errors, _say, _stop_flag, app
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
        try:
            with _stop_flag() as stop:  # Ctrl-C or SIGTERM: stop at the next condition, keep what ended
                ev = api.evaluate(run_dir, conditions=conditions, grid=grid, seed=seed, at=at, figures=True,
                                  log=_say, should_stop=stop)
        except KeyboardInterrupt:  # a second Ctrl-C: the episodes whose evaluation ended are written
            _say(f"interrupted again: stopped at once; the evaluations that had ended are in {run_dir}")
            raise typer.Exit(EXIT_INTERRUPTED) from None
        if ev.episodes:
            if ev.at is not None:
                _print_curves(ev.run, ev.at, ev.episodes, json_out)
            else:
                _print_evaluations(ev.run, ev.episodes, ev.figures, json_out)
        if ev.stopped:
            what = "learning curve(s) written" if ev.at is not None else "episode(s) evaluated"
            _say(f"interrupted: {len(ev.episodes)} of {ev.run.episodes()} {what}; "
                 "run the same kickctl evaluate again for all of them")
            raise typer.Exit(EXIT_INTERRUPTED)
