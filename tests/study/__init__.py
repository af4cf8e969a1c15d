"""Tests of kickctl.study."""
