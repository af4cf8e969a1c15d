"""Tests of kickctl.learning."""
