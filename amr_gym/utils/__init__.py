"""Small helpers every layer may use: atomic files and result sets (:mod:`atomic`), the
parameter dataclasses' type checks (:mod:`checks`), where independent jobs run, here or
on a Ray cluster (:mod:`engine`), the software environment and its lock file
(:mod:`environment`).

May import: nothing of amr_gym (the standard library and numpy; matplotlib and ray
lazily, inside the functions that need them).
"""
