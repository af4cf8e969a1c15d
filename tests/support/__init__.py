"""The test suite's helpers that are not fixtures (the fixtures are in ``tests/conftest.py``).

* :mod:`~tests.support.paths`: the checkout's folders (``ROOT``, ``DATA``, ``REGIMENS``, ``DOCS``);
* :mod:`~tests.support.clirun`: the command line in-process, through Typer's runner;
* :mod:`~tests.support.processes`: the command line as a process (``kickctl_proc``, ``wait_for_lines``,
  ``trials_bytes``) and the emulated bridge as one (``start_bridge``);
* :mod:`~tests.support.golden`: the recorded golden episodes and their replay;
* :mod:`~tests.support.worlds`, :mod:`~tests.support.toy_cell`, :mod:`~tests.support.flights`,
  :mod:`~tests.support.gp_data`: worlds, a cell, flights and data with known truth;
* :mod:`~tests.support.carried`: the checks both ``--init-from`` test files make;
* :mod:`~tests.support.figures`, :mod:`~tests.support.markdown_check`, :mod:`~tests.support.browser`:
  a PNG, generated Markdown and an HTML page checked as a reader sees them;
* :mod:`~tests.support.mlflow_server`: an MLflow tracking server on loopback;
* :mod:`~tests.support.seeds`: the seeds ``global_random_seed`` runs.
"""
