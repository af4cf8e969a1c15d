"""Tests of kickctl.gym."""
