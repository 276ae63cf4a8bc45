"""Classroom assignments of amr-gym, graded by :mod:`assignments.grade`."""
