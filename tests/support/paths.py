"""The checkout's folders, for the tests that read its files or run commands in it."""

from __future__ import annotations

from pathlib import Path

#: the checkout (the folder holding kickctl/, tests/, regimens/, docs/)
ROOT = Path(__file__).resolve().parents[2]
#: the tests' data files: the broken regimens (bad-*.yaml), the golden recordings (golden/)
DATA = ROOT / "tests" / "data"
#: the shipped regimens
REGIMENS = ROOT / "regimens"
#: the documentation
DOCS = ROOT / "docs"
