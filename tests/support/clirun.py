"""The command line in-process, through Typer's runner: ``cli("train", path, "--backend", "analytic")``, and
the lines a result wrote to stderr (:func:`err_lines`)."""

from __future__ import annotations

from typer.testing import CliRunner

from kickctl.cli import app


def cli(*args, env=None):
    """Run ``kickctl *args`` (each turned into text); the result, after checking that no traceback
    reached the user (every failure must be one clear line)."""
    res = CliRunner().invoke(app, [str(a) for a in args], env=env)
    assert "Traceback" not in res.output, res.output
    return res


def err_lines(res) -> list[str]:
    """The non-blank lines a command's result wrote to stderr, without PyBullet's build banner (which the
    library prints on import, not kickctl)."""
    return [line for line in res.stderr.splitlines() if line.strip() and "pybullet build time" not in line]
