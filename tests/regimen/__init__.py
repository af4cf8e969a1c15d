"""Tests of kickctl.regimen."""
