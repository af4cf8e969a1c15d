"""Tests of kickctl.backends.hardware."""
