"""The command line in-process, through Typer's runner: ``cli("train", path, "--backend", "analytic")``."""

from __future__ import annotations

from typer.testing import CliRunner

from kickctl.cli import app


def cli(*args, env=None):
    """Run ``kickctl *args`` (each turned into text); the result, after checking that no traceback
    reached the user (every failure must be one clear line)."""
    res = CliRunner().invoke(app, [str(a) for a in args], env=env)
    assert "Traceback" not in res.output, res.output
    return res
