"""``python -m assignments.grade``: the checkout's entry point to
:mod:`amr_gym.classroom.grade`.
"""

from amr_gym.classroom.grade import main

if __name__ == "__main__":
    raise SystemExit(main())
