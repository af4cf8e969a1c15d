"""Fixtures shared by the test files: one name, one meaning.

The backends come per task and per world, named for both, so that a test says which world it kicks in
(``rolling`` used to mean the analytic backend in some files, the PyBullet one in another, and a
regimen with its backend in a third). Each is built once per test module (module scope, as the files
built them before) and closed at its end.

Shared plain helpers (not fixtures) live beside this file as modules: ``clirun`` (the CLI through
Typer's runner), ``worlds``, ``toy_cell``, ``flights``.
"""

from __future__ import annotations

import pytest

from kickctl.tasks import ROLLING, STAND


def _backend(name: str, task):
    from kickctl.backends import make_backend

    backend = make_backend(name, task)
    yield backend
    backend.close()


@pytest.fixture(scope="module")
def analytic_rolling():
    """The analytic backend for the rolling task (closed form, fast)."""
    yield from _backend("analytic", ROLLING)


@pytest.fixture(scope="module")
def analytic_stand():
    """The analytic backend for the stand task."""
    yield from _backend("analytic", STAND)


@pytest.fixture(scope="module")
def pybullet_rolling():
    """The PyBullet backend for the rolling task (one client per module)."""
    yield from _backend("pybullet", ROLLING)


@pytest.fixture(scope="module")
def pybullet_stand():
    """The PyBullet backend for the stand task."""
    yield from _backend("pybullet", STAND)
