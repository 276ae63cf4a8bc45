"""Each sub-env's random generator in the vector env, seeded and drawn exactly as the
scalar env's ``np_random``, with the measurement noise drawn in blocks.

The scalar env draws, per episode: the start offset (``uniform``, if on), then one
``normal`` per observation. Drawing a block of normals at once gives the same numbers
(numpy's ``normal(size=k)`` is ``k`` successive draws), but moves the generator past the
episode's end; so the state before each block is kept, and at the episode's end
:meth:`SubEnvRandom.start_episode` rewinds to it and redraws just the normals used.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding

#: Normal draws buffered per sub-env.
NOISE_BLOCK = 256


class SubEnvRandom:
    """The generators of ``n`` sub-envs, and their buffered noise of std ``sigma``."""

    def __init__(self, n: int, sigma: float) -> None:
        self.sigma = float(sigma)
        # None until a sub-env's first reset (typed Any: every use comes after it).
        self.generators: list[Any] = [None] * n
        self.seeds: list[int | None] = [None] * n
        self.block = np.zeros((n, NOISE_BLOCK))
        self.pos = np.full(n, -1, dtype=np.int64)  # -1: no block drawn
        self._state: list[Any] = [None] * n

    def start_episode(self, i: int, seed: int | None) -> np.random.Generator:
        """Sub-env ``i``'s generator, positioned as the scalar env's at ``reset(seed=)``:
        seeded anew, created from entropy on first use, or just after the last draw used.
        """
        if seed is not None:
            self.generators[i], self.seeds[i] = seeding.np_random(seed)
            self.pos[i] = -1
        elif self.generators[i] is None:
            self.generators[i], self.seeds[i] = seeding.np_random()
        elif self.pos[i] >= 0:
            rng = self.generators[i]
            rng.bit_generator.state = self._state[i]
            if self.pos[i] > 0:
                rng.normal(0.0, self.sigma, size=int(self.pos[i]))
            self.pos[i] = -1
        return self.generators[i]

    def refill(self, i: int) -> None:
        """Draw sub-env ``i``'s next block of normals (after the reset's own draws)."""
        rng = self.generators[i]
        self._state[i] = rng.bit_generator.state
        self.block[i] = rng.normal(0.0, self.sigma, size=NOISE_BLOCK)
        self.pos[i] = 0

    def refill_spent(self, mask: np.ndarray) -> None:
        """Draw the next block of each sub-env of ``mask`` whose block is used up (the
        compiled step, :func:`amr_gym.plants._batch_kernels.finish_step`, reads ``block``
        at ``pos`` and advances ``pos``).
        """
        for i in np.flatnonzero(mask & (self.pos >= NOISE_BLOCK)):
            self.refill(int(i))
