"""Tests of kickctl.training."""
