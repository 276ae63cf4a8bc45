"""Classroom assignments: the autograder (:mod:`~amr_gym.classroom.grade`). The students'
templates live in the repository's ``assignments/`` folder.

May import: every layer below the CLI except :mod:`amr_gym.train`.
"""
