"""``kickctl bridge``: serve the hardware bridge protocol; ``--emulate`` serves the emulated cell
(:mod:`kickctl.backends.hardware.emulator`)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from kickctl.cli.common import EXIT_FAILED, CliError, _errors, app


@app.command()
def bridge(
    emulate: Annotated[bool, typer.Option("--emulate", help="Serve an emulated robot cell instead of the real one.")] = False,
    host: Annotated[str, typer.Option(help="Address to listen on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port to listen on.")] = 47300,
    fault: Annotated[Optional[list[str]], typer.Option("--fault", help="Injected fault, e.g. drop-after=5, delay=0.2, estop-at=7, slow-reset=2.0 (repeatable).")] = None,
    token_file: Annotated[Optional[str], typer.Option(help="File holding the shared session token.")] = None,
    record: Annotated[Optional[str], typer.Option(help="Record the session's messages to this file.")] = None,
    tracker_noise: Annotated[bool, typer.Option("--tracker-noise/--no-tracker-noise", help="Emulate motion-capture noise.")] = True,
) -> None:
    """Serve the hardware bridge (or an emulated cell) that the hardware backend talks to."""
    with _errors():
        try:
            from kickctl.backends.hardware.emulator import serve_cli
        except ImportError as e:
            raise CliError(f"the hardware bridge is not available: {e}", EXIT_FAILED) from None
        code = serve_cli(emulate=emulate, host=host, port=port, faults=list(fault or []), token_file=token_file,
                         record=record, tracker_noise=tracker_noise)
        raise typer.Exit(int(code or 0))
