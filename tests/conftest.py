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


def _backend_fixture(backend: str, task, doc: str):
    """A module-scoped fixture named ``<backend>_<task>``: the backend built for the task, closed after."""

    def fixture():
        from kickctl.backends import make_backend

        built = make_backend(backend, task)
        yield built
        built.close()

    fixture.__doc__ = doc
    return pytest.fixture(fixture, scope="module", name=f"{backend}_{task.name}")


analytic_rolling = _backend_fixture("analytic", ROLLING, "The analytic backend for the rolling task (closed form).")
analytic_stand = _backend_fixture("analytic", STAND, "The analytic backend for the stand task.")
pybullet_rolling = _backend_fixture("pybullet", ROLLING, "The PyBullet backend for the rolling task.")
pybullet_stand = _backend_fixture("pybullet", STAND, "The PyBullet backend for the stand task.")
