"""The GP forward model before issue 19 (``gp_baseline``, verbatim) put in place of today's, for the benchmarks
that run both (``bench_gp_forward.py``, ``gp_sample_efficiency.py``): one place that says what the swap is."""

from __future__ import annotations


def swap_in() -> tuple:
    """Make the learners build ``gp_baseline.GPForward`` and evaluation solve one condition at a time (the
    baseline has no batched solve); returns what was there, for :func:`restore`."""
    import gp_baseline

    import kickctl.evaluation as evaluation
    import kickctl.learning.gp as gp

    saved = gp.GPForward, evaluation._predict_all
    gp.GPForward, evaluation._predict_all = gp_baseline.GPForward, (lambda *a: None)
    return saved


def restore(saved: tuple) -> None:
    import kickctl.evaluation as evaluation
    import kickctl.learning.gp as gp

    gp.GPForward, evaluation._predict_all = saved
