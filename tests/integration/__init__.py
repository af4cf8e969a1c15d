"""Tests of the whole product against a record made outside it: the recorded golden episodes, the docs' commands,
another machine's floating point, a new user's sessions (not one package: tests/__init__.py)."""
