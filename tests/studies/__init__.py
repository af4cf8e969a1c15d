"""Tests of kickctl.studies."""
