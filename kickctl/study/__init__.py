"""Studies: cells x a root seed x episodes, run (or reused) as one sweep, and what every report reads.

A :class:`Study` is a list of :class:`Cell` (a regimen file, its overrides, a name), a root seed, an
episode count, and optionally a backend and the checkpoints of the learning curves. :func:`run_study`
makes its sweep folder with :mod:`kickctl.sweeps`, or continues a stopped one, or reuses a finished
one, and only when the fingerprint of the resolved cells (:func:`kickctl.sweeps.fingerprint_of`,
stored in ``sweep.json``) is the one asked for: otherwise it refuses, naming every difference (cell,
field, old -> new). Then every episode is evaluated and, at the checkpoints, its anytime curve
written (:mod:`kickctl.evaluation`, through the run engine's evaluation jobs; curves already on
disk are kept).

What the reports read: :class:`ResultTable` (one row per episode of every cell: the cell's config
and the episode's metrics, with curve points; filter, group by cell, rows as dicts, pandas if it
is installed), the Markdown formatters of :mod:`kickctl.study.markdown` (one way to write mean ±
s.e. (n=), median [IQR], IQM, p values and tables), and the common figures of
:mod:`kickctl.study.figures`.

A run that starts from another one (``--init-from``) is not a sweep cell: :func:`run_initialised`
makes, resumes or reuses it by the same rule, beside the study's sweep.
"""

from kickctl.study.markdown import (fmt_iqm, fmt_mean, fmt_median_iqr, fmt_p, markdown_table, results_markdown,
                                    compare_markdown)
from kickctl.study.spec import Cell, Study, StudyResult, run_initialised, run_study
from kickctl.study.table import ResultTable
from kickctl.sweeps import FingerprintMismatch

__all__ = ["Cell", "Study", "StudyResult", "run_study", "run_initialised", "ResultTable", "FingerprintMismatch", "fmt_mean",
           "fmt_median_iqr", "fmt_iqm", "fmt_p", "markdown_table", "results_markdown", "compare_markdown"]
