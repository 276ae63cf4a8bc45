"""Classroom assignments: the autograder. The students' templates live in the
repository's ``assignments/`` folder.

- :mod:`~amr_gym.classroom.grade`: the verdict, :func:`~amr_gym.classroom.grade.grade`
  and the command line (``python -m amr_gym.classroom.grade``);
- :mod:`~amr_gym.classroom.sandbox`: the student's code in its own process, behind a
  pipe (the process runs :mod:`~amr_gym.classroom._runner`), with time limits;
- :mod:`~amr_gym.classroom.secret`: hidden tracks, seeds, noise and robots from the
  instructor's secret;
- :mod:`~amr_gym.classroom.criteria`: the bar of ``beat_lead`` and its runs;
- :mod:`~amr_gym.classroom.reidentify`: the hidden robot and the bar of
  ``reidentify_noise``;
- :mod:`~amr_gym.classroom.report`, :mod:`~amr_gym.classroom.batch`: CSV, Markdown
  reports, figures; a folder graded in parallel.

May import: every layer below the CLI except :mod:`amr_gym.train`.
"""
