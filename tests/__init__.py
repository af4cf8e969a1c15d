"""kickctl's test suite, laid out as the package it tests.

A folder mirrors a package of kickctl (``tests/learning/`` tests ``kickctl/learning/``,
``tests/learning/gp/`` its Gaussian processes, ``tests/backends/hardware/`` the hardware backend, ...);
the files at this level test kickctl's top-level modules (``test_layers.py`` tests
``kickctl/layers.py``), and ``test_seeds.py`` the suite's own seeds (:mod:`tests.support.seeds`).
``tests/integration/`` holds the tests of the whole product against a record made outside it: the
recorded golden episodes, the docs' commands, another machine's floating point, a new user's sessions.

The helpers that are not fixtures live in :mod:`tests.support`; the fixtures in ``conftest.py``;
data files in ``tests/data/``. Each folder is a package, so two test files may share a name, and the
helpers are imported by their full name (``from tests.support.clirun import cli``). Tests use
kickctl's public names; a private one only where ``kickctl.layers.TEST_PRIVATE`` says why.
"""
