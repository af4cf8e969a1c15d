"""The one error of run directories, raised by every module of :mod:`kickctl.runs`."""

from __future__ import annotations

__all__ = ["RunError"]


class RunError(RuntimeError):
    """A run directory is missing, malformed, locked or cannot be created."""
