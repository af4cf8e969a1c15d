"""Tests of kickctl.backends."""
