"""Classroom assignments of amr-gym (templates; not installed by the wheel), graded by
:mod:`amr_gym.classroom.grade` (`python -m assignments.grade`).
"""
