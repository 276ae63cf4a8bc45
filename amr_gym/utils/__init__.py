"""Small helpers every layer may use: atomic files and result sets (:mod:`atomic`), the
parameter dataclasses' type checks (:mod:`checks`).

May import: nothing of amr_gym (the standard library and numpy; matplotlib lazily).
"""
