"""The small convolutional feature extractor of the pixel policy (``PPO-CNN``).

Three conv layers (16 filters 8x8 stride 4, 32 filters 4x4 stride 2, 32 filters 3x3
stride 1, ReLU) and one linear layer to ``features_dim`` (default 64): on the env's
``60 x 80`` camera image, stacked over a few frames, about 70k weights and a third of the
multiply-adds of SB3's ``NatureCNN`` (which is sized for 84 x 84 Atari frames and ends in
512 features). The images arrive scaled to [0, 1] (SB3's ``normalize_images``).

This module imports torch and stable-baselines3 at import time; it is imported only to
train or load the pixel policy. The safe zip loader (:mod:`amr_gym.baselines.sb3_zip`)
accepts this class, by its qualified name, as the one custom feature extractor a zip may
name.
"""

from __future__ import annotations

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class SmallCNN(BaseFeaturesExtractor):
    """Conv features of a channels-last or channels-first image box (SB3 transposes
    channels-last images to channels-first before the extractor).

    Args:
        observation_space: the (channels-first) image box the policy sees.
        features_dim: size of the output feature vector.
    """

    def __init__(self, observation_space: spaces.Box, features_dim: int = 64) -> None:
        super().__init__(observation_space, features_dim)
        channels = int(observation_space.shape[0])
        self.cnn = nn.Sequential(
            nn.Conv2d(channels, 16, kernel_size=8, stride=4),
            nn.ReLU(),
            nn.Conv2d(16, 32, kernel_size=4, stride=2),
            nn.ReLU(),
            nn.Conv2d(32, 32, kernel_size=3, stride=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            sample = torch.zeros((1, *observation_space.shape), dtype=torch.float32)
            flat = int(self.cnn(sample).shape[1])
        self.linear = nn.Sequential(nn.Linear(flat, features_dim), nn.ReLU())

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """Features of a batch of images."""
        return self.linear(self.cnn(observations))
