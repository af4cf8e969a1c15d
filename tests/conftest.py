"""Fixtures shared by the test files: one name, one meaning.

The backends come per task and per world, named for both, so that a test says which world it kicks in
(``rolling`` used to mean the analytic backend in some files, the PyBullet one in another, and a
regimen with its backend in a third). Each is built once per test module (module scope, as the files
built them before) and closed at its end.

Shared plain helpers (not fixtures) live in the package :mod:`tests.support` (``clirun``: the CLI through
Typer's runner, ``processes``, ``worlds``, ``toy_cell``, ``flights``, ``gp_data``, ``golden``, ...).

``global_random_seed`` (as scikit-learn's): the seed of a statistical test, one that asserts something
about a random draw (a rate, a mean, a coverage, a convergence), so that its claim is checked for more
than one trusted seed. The seeds come from the environment variable ``KICKCTL_TESTS_GLOBAL_RANDOM_SEED``:

* unset or empty: one fixed seed, :data:`tests.support.seeds.DEFAULT_SEED` (42), so a plain run is quick and
  reproducible;
* an integer ``N``: that seed;
* a range ``A-B``: every seed from A to B inclusive (each test runs once per seed);
* a list ``A,B,C`` (items may be ranges): those seeds;
* ``all``: seeds 0-99.

For example ``KICKCTL_TESTS_GLOBAL_RANDOM_SEED=0-9 python -m pytest -q -k global_random_seed`` (or the
test files) runs every converted test on ten seeds. A test that fails for some seed makes a claim that
is not true of the draw, only of one seed: fix the claim (with a tolerance from the statistics of the
draw), not the seed.
"""

from __future__ import annotations

import os

# One BLAS and OpenMP thread per process, before numpy is first imported (kickctl.tasks, below), and inherited
# by every process a test starts: pytest-xdist already runs one worker per core (pyproject's addopts,
# -n 2), so a worker that threads its BLAS as well puts two threads on each core. Measured on the 2-core
# machine, the whole suite took 4 min 47 s with one thread against 4 min 57 s without, user time 7:44 against
# 8:01; the suite passes either way. A user's setting is kept. (The machine fingerprint that a resume and the
# golden replays compare has no thread count in it.)
for _threads in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_threads, "1")

import pytest  # noqa: E402

from kickctl.tasks import ROLLING, STAND  # noqa: E402
from tests.support.seeds import SEED_VARIABLE, parse_seeds  # noqa: E402


def pytest_generate_tests(metafunc):
    """Parametrise ``global_random_seed`` over the seeds the environment names."""
    if "global_random_seed" in metafunc.fixturenames:
        metafunc.parametrize("global_random_seed", parse_seeds(os.environ.get(SEED_VARIABLE)))


def pytest_collection_modifyitems(config, items):
    """Put the test files marked ``cost`` first, the costliest first, each file's tests kept together and in
    order (a stable sort on the file's mark); the other files follow in their collection order.

    A slow file says so (at its end), ``pytestmark = pytest.mark.cost(58)``: about the seconds it takes on one
    worker of the full suite on the 2-core machine (only the order matters). ``--dist loadfile --no-loadscope-reorder``
    (pyproject's addopts) hands the files to the two xdist workers in this order, each to the next worker
    free: the longest files start first and the short ones fill the end, so neither worker idles while the
    other finishes a slow file (xdist's own order, by number of tests, put the slow files of few tests,
    Ray's sweeps and the RL study, last)."""

    def cost(item) -> float:
        module = item.getparent(pytest.Module)
        mark = module.get_closest_marker("cost") if module is not None else None
        return float(mark.args[0]) if mark is not None else 0.0

    items.sort(key=lambda item: -cost(item))


MLFLOW_TESTS = "tests/test_export_mlflow.py"


def _mlflow_installed(config) -> bool:
    """Whether MLflow is installed and tests are to run (not ``--collect-only``)."""
    import importlib.util

    return not config.option.collectonly and importlib.util.find_spec("mlflow") is not None


def _mlflow_tests_selected(config) -> bool:
    """Whether the paths pytest was given include tests/test_export_mlflow.py, and MLflow is installed."""
    from pathlib import Path

    if not _mlflow_installed(config):
        return False
    target = (Path(config.rootpath) / MLFLOW_TESTS).resolve()
    for arg in config.args:
        path = (Path(config.invocation_params.dir) / arg.split("::")[0]).resolve()
        if path == target or path in target.parents:
            return True
    return False


def _start_mlflow(config) -> None:
    from tests.support import mlflow_server

    config.kickctl_mlflow_server = mlflow_server.start()


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    """pytest-xdist's controller, as it sets up each worker: start the MLflow tracking server of
    tests/test_export_mlflow.py once, before the workers collect, if that file is among the paths given, and
    hand each worker its address. Its slow start (a fresh store migrated: 5-10 s of one core, twice that on
    the loaded machine) then overlaps the workers' start and the tests before that file, which its fixture
    only waits for (it starts one itself when it finds none)."""
    config = node.config
    if not hasattr(config, "kickctl_mlflow_server"):
        config.kickctl_mlflow_server = None
        if _mlflow_tests_selected(config):
            _start_mlflow(config)
    if config.kickctl_mlflow_server is not None:
        node.workerinput["kickctl_mlflow_uri"] = config.kickctl_mlflow_server.uri


def pytest_collection_finish(session):
    """Without pytest-xdist (``-n0``): start the MLflow server now, if its tests are to run, so that its start
    overlaps the tests before them as far as one process can (not at all; it is started, not waited for)."""
    config = session.config
    if hasattr(config, "workerinput"):   # a pytest-xdist worker: its controller started the server
        return
    config.kickctl_mlflow_server = None
    if _mlflow_installed(config) and any(item.nodeid.startswith(MLFLOW_TESTS) for item in session.items):
        _start_mlflow(config)


def pytest_sessionfinish(session):
    srv = getattr(session.config, "kickctl_mlflow_server", None)
    if srv is not None:  # the controller's (or -n0's) server: stopped once every worker is done
        srv.stop()


def pytest_report_header(config):
    return f"{SEED_VARIABLE}: {parse_seeds(os.environ.get(SEED_VARIABLE))}"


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


@pytest.fixture
def drawn(monkeypatch):
    """Every figure the test saves, by the path it was saved to (``Path -> matplotlib Figure``), kept after
    the code under test closed it, so that a figure test reads what was drawn (axes, lines, points, labels,
    legends), not only that a PNG was written."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

    view = _Drawn()
    save = Figure.savefig

    def savefig(fig, fname, *args, **kwargs):
        if isinstance(fname, (str, os.PathLike)):
            view.saved[Path(fname).resolve()] = (fig, kwargs.get("dpi") or fig.dpi)
        return save(fig, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return view


class _Drawn:
    """The figures saved so far: ``drawn[path]`` the Figure, ``drawn.check(path)`` its PNG checked
    (:func:`tests.support.figures.check_png` at the figure's size and dpi)."""

    def __init__(self):
        self.saved: dict = {}

    def __getitem__(self, path):
        from pathlib import Path

        return self.saved[Path(path).resolve()][0]

    def __len__(self):
        return len(self.saved)

    def check(self, path, **kw):
        """The Figure saved at ``path``, after checking the PNG there is a picture of it."""
        from pathlib import Path

        from tests.support.figures import check_png

        fig, dpi = self.saved[Path(path).resolve()]
        check_png(path, size=fig.get_size_inches() * dpi, **kw)
        return fig
