"""Tests of kickctl.api."""
