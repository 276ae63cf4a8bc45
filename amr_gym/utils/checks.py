"""Type checks the parameter dataclasses share: a number is a Python or numpy real, and
never a bool (``True`` is not 1.0 here).

This module imports no gymnasium.
"""

from __future__ import annotations

import numpy as np


def is_real(value) -> bool:
    """A Python or numpy int or float, not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def is_int(value) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
