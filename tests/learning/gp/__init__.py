"""Tests of kickctl.learning.gp."""
