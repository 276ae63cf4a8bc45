"""PPO-CNN on a batch of episodes, each episode's actions bit for bit the scalar loop's,
at a fraction of :class:`~amr_gym.baselines.batched.PerEpisode`'s cost.

A float32 network run on a batch rounds otherwise than on one row wherever the kernel's
summation order depends on the batch size (a matrix product blocks the batch rows with
the output positions), and the whole pixels of the raster camera amplify that into
different trajectories (:class:`~amr_gym.baselines.batched.PerEpisode`). Not every layer
does: an element-wise layer never, and a convolution whose kernel works image by image
gives each image the result of a batch of one. :class:`ExactBatchCNN` therefore runs the
actor's layers in order (the feature extractor's ``cnn`` and ``linear`` chains, the policy
net, the action net), the leading ones that give every row exactly what a batch of one
gives on the whole batch at once, and the rest row by row, as the scalar loop's
:class:`~amr_gym.baselines.forward.Forward` does. Which layers lead is measured, not
assumed: on the first batch of each size the batch's output of each layer is compared,
bit for bit, with its rows' outputs one at a time, up to the first layer where one row
differs (with this machine's torch build, the first two convolutions of PPO-CNN's
``SmallCNN`` pass, the third and the linear layers do not). The kernels a layer runs
depend on the shapes and the thread count, not on the values, so one batch decides for
every batch of that size; ``tests/test_exact_batch.py`` checks whole episodes against
the scalar loop.

The frame stacks are :class:`~amr_gym.baselines.learned.ImageFeatures`' (newest frame in
channel 0, the first frame repeated), one per episode, shifted in one array operation;
the action is the scalar entry's (clip to the action box, then to [-1, 1], times the
action limit, float32).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Feature extractors whose ``forward`` is ``linear(cnn(x))``, two ``nn.Sequential`` s.
CHAINED_EXTRACTORS: tuple[str, ...] = ("SmallCNN", "NatureCNN")


def actor_layers(policy: Any) -> list | None:
    """The modules the deterministic action of ``policy`` runs through, in order, or None
    if its feature extractor or policy net is not a known chain.
    """
    from torch import nn

    extractor = policy.pi_features_extractor
    if type(extractor).__name__ not in CHAINED_EXTRACTORS:
        return None
    net = getattr(policy.mlp_extractor, "policy_net", None)
    parts = (getattr(extractor, "cnn", None), getattr(extractor, "linear", None), net)
    layers: list = [policy.action_net]
    for part in reversed(parts):
        if not isinstance(part, nn.Sequential):
            return None
        layers[:0] = list(part)
    return layers


def supports(controller: Any) -> bool:
    """Whether :class:`ExactBatchCNN` computes ``controller``'s actions (a
    :class:`~amr_gym.baselines.learned.CNNPolicy` of exactly that type whose model the
    per-row forward serves, with a chained feature extractor).
    """
    from amr_gym.baselines import forward
    from amr_gym.baselines.learned import CNNPolicy

    if type(controller) is not CNNPolicy:
        return False
    policy = getattr(controller.model, "policy", None)
    return policy is not None and forward.supports(policy) and actor_layers(policy) is not None


class ExactBatchCNN:
    """A :class:`~amr_gym.baselines.learned.CNNPolicy` on ``n`` episodes at once, every
    action the scalar entry's bit for bit (module docstring).

    Args:
        scalar: the scalar entry (its model is shared; :func:`supports` must hold).

    Raises:
        TypeError: the entry is not one :func:`supports` names.
    """

    def __init__(self, scalar: Any) -> None:
        if not supports(scalar):
            raise TypeError(
                "expected a CNNPolicy whose SB3 policy has a Gaussian action and a "
                f"{' or '.join(CHAINED_EXTRACTORS)} feature extractor, got "
                f"{type(scalar).__name__}"
            )
        from stable_baselines3.common.preprocessing import preprocess_obs

        self.name = scalar.name
        self.config = scalar.features.config
        self.channels_first = scalar.channels_first
        self.policy = scalar.model.policy
        self.layers: list = actor_layers(self.policy) or []
        self._preprocess = preprocess_obs
        space = self.policy.action_space
        self._low, self._high = space.low, space.high
        #: Leading layers run on the whole batch, by (batch size, torch threads).
        self.lead: dict[tuple[int, int], int] = {}
        self.reset(0)

    def reset(self, n: int) -> None:
        """Forget the frame stacks of ``n`` episodes."""
        height, width, frames = self.config.shape
        #: The stacks frames first, ``(n, frames, H, W)``: a shift by one frame moves
        #: whole images.
        self._frames = np.zeros((n, frames, height, width), dtype=np.uint8)
        self._fresh = True

    def observe(self, obs: np.ndarray) -> np.ndarray:
        """Push one camera image per episode, ``(n, 60, 80, 1)`` uint8; the stacks,
        ``(n, 60, 80, frames)`` (a view).
        """
        from amr_gym.baselines.batched import camera_images

        newest = camera_images(obs, len(self._frames), self.config.shape)[..., 0]
        if self._fresh:
            self._frames[:] = newest[:, None]
            self._fresh = False
        else:  # np.roll by one frame (numpy buffers the overlapping copy)
            self._frames[:, 1:] = self._frames[:, :-1]
            self._frames[:, 0] = newest
        return np.moveaxis(self._frames, 1, 3)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """dV for each episode's camera image, ``(n, 1)`` float32."""
        import torch

        stack = self.observe(obs)
        rows = self._frames if self.channels_first else np.ascontiguousarray(stack)
        with torch.inference_mode():
            x: Any = self._preprocess(  # a tensor, for an image box
                torch.from_numpy(rows), self.policy.observation_space, self.policy.normalize_images
            )
            key = (len(rows), torch.get_num_threads())
            if key not in self.lead:
                self.lead[key] = self._leading(x)
            k = self.lead[key]
            for layer in self.layers[:k]:
                x = layer(x)
            means = []
            for i in range(len(rows)):
                y = x[i : i + 1]
                for layer in self.layers[k:]:
                    y = layer(y)
                means.append(y.numpy())
        actions = np.clip(np.concatenate(means).reshape(len(rows), -1), self._low, self._high)
        a = np.clip(actions[:, :1].astype(np.float64), -1.0, 1.0) * self.config.action_limit_v
        return a.astype(np.float32)

    def _leading(self, x) -> int:
        """How many leading layers give each row of ``x`` its batch-of-one result."""
        import torch

        if len(x) < 2:
            return 0  # a batch of one: nothing to gain
        for k, layer in enumerate(self.layers):
            batch = layer(x)
            if not torch.equal(batch, torch.cat([layer(x[i : i + 1]) for i in range(len(x))])):
                return k
            x = batch
        return len(self.layers)
