"""Tests of kickctl.runs."""
