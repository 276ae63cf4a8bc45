"""The controller protocol shared by every entry of the benchmark."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Controller(Protocol):
    """A policy for AMRTrack-v0.

    ``reset()`` is called before every episode; ``act(obs)`` once per step with the env's
    observation, returning dV in volts (shape (1,)). A controller keeps whatever history it
    needs (past errors, past actions) itself.
    """

    def reset(self) -> None:
        """Forget the previous episode."""
        ...

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action for this observation."""
        ...
