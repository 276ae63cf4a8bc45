"""Small helpers every layer may use (atomic files and result sets).

May import: nothing of amr_gym (the standard library only; numpy and matplotlib lazily).
"""
