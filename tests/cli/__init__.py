"""Tests of kickctl.cli."""
