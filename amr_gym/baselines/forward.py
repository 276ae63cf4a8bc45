"""An exact, fast ``predict`` for one observation of an SB3 policy.

``model.predict(obs, deterministic=True)`` on one observation spends most of its time
outside the network (400 us a row for PPO-DR's 64 x 64 MLP here, against about 100 us
for its torch modules): it switches the policy to eval mode, copies and reshapes the
observation, checks its shape, builds a ``torch.distributions.Normal`` and converts the
LSTM state to numpy and back. :class:`ExactModel` keeps the ops that make the number and
drops the rest: :class:`Forward`, for an actor-critic policy with a diagonal Gaussian
(SB3's ``ActorCriticPolicy``, ``ActorCriticCnnPolicy``, sb3-contrib's
``RecurrentActorCriticPolicy``), on a batch of one, runs

1. the observation as a tensor (``torch.from_numpy``, no copy) of shape ``(1, *space)``;
2. SB3's own ``preprocess_obs`` (``float()``, and ``/ 255.0`` for an image) and the
   policy's actor feature extractor;
3. for the recurrent policy, sb3-contrib's own ``_process_sequence`` on the LSTM state
   and ``episode_start`` as the float32 tensors ``predict`` makes of them (the new state
   back as numpy, as ``predict`` returns it);
4. ``mlp_extractor.forward_actor`` and ``action_net``: the Gaussian's mean, which is the
   deterministic action;
5. numpy, ``np.clip`` to the action box, the batch axis dropped as ``predict`` does,

under ``torch.inference_mode`` (the kernels of ``no_grad``). These are the tensor
operations ``predict`` runs, on the same shapes, so the action is ``predict``'s bit for
bit (``tests/test_exact_forward.py``: every shipped zip, random and real observations,
whole episodes, one and two torch threads). A batch of more than one observation, a
shape ``predict`` would transpose or refuse, a stochastic action or a policy in training
mode are left to ``predict`` (:meth:`Forward.__call__` returns None).
:class:`~amr_gym.baselines.sb3_zip.SafeModel` (every zip the safe loader reads, so every
shipped entry, in the scalar loop and per episode on the vector env) predicts through it.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def supports(policy: Any) -> bool:
    """Whether :class:`Forward` computes ``policy``'s deterministic actions itself (an SB3
    actor-critic policy with a diagonal Gaussian on a Box action, unsquashed, no gSDE).
    """
    try:
        from gymnasium import spaces
        from stable_baselines3.common.distributions import DiagGaussianDistribution
        from stable_baselines3.common.policies import ActorCriticPolicy
    except ImportError:
        return False
    return (
        isinstance(policy, ActorCriticPolicy)
        and isinstance(policy.action_dist, DiagGaussianDistribution)
        and isinstance(policy.action_space, spaces.Box)
        and isinstance(policy.observation_space, spaces.Box)
        and not policy.squash_output
        and not getattr(policy, "use_sde", False)
    )


class Forward:
    """The deterministic action of ``policy`` on one observation, bit for bit its
    ``predict``'s (module docstring).

    Args:
        policy: an SB3 policy that :func:`supports` names.

    Raises:
        TypeError: ``policy`` is not one :func:`supports`.
    """

    def __init__(self, policy: Any) -> None:
        if not supports(policy):
            raise TypeError(
                "expected an SB3 actor-critic policy with a Gaussian action on a Box "
                f"(no gSDE, no squashing), got {type(policy).__name__}"
            )
        from stable_baselines3.common.preprocessing import preprocess_obs

        self.policy = policy
        self._space = tuple(policy.observation_space.shape)
        self._action_shape = tuple(policy.action_space.shape)
        self._low, self._high = policy.action_space.low, policy.action_space.high
        self._preprocess = preprocess_obs
        self._recurrent = hasattr(policy, "lstm_actor")

    def __call__(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any] | None:
        """``predict(observation, state, episode_start, deterministic)``'s result for one
        observation (shape the space's, or ``(1, *space)``) with ``deterministic=True``;
        None for anything else (the caller then runs ``predict``).
        """
        policy = self.policy
        if not deterministic or not isinstance(observation, np.ndarray) or policy.training:
            return None
        if observation.shape == self._space:
            vectorized = False
        elif observation.shape == (1, *self._space):
            vectorized = True
        else:
            return None
        import torch

        with torch.inference_mode():
            arr = np.ascontiguousarray(observation).reshape((1, *self._space))
            x = torch.from_numpy(arr if arr.flags.writeable else arr.copy())
            pre = self._preprocess(x, policy.observation_space, policy.normalize_images)
            features = policy.pi_features_extractor(pre)
            if self._recurrent:
                features, lstm = policy._process_sequence(
                    features, self._state(state), self._starts(episode_start), policy.lstm_actor
                )
                state = (lstm[0].numpy(), lstm[1].numpy())
            mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
            actions = mean.numpy().reshape((-1, *self._action_shape))
        actions = np.clip(actions, self._low, self._high)
        return (actions if vectorized else actions.squeeze(axis=0)), state

    def _state(self, state: Any):
        """The LSTM state as the pair of float32 tensors ``predict`` makes of it."""
        import torch

        if state is None:  # predict's zeros: float64 numpy, then float32 tensors
            zeros = np.zeros(self.policy.lstm_hidden_state_shape)
            state = (zeros, zeros)
        return (
            torch.tensor(state[0], dtype=torch.float32),
            torch.tensor(state[1], dtype=torch.float32),
        )

    @staticmethod
    def _starts(episode_start: Any):
        import torch

        start = np.array([False]) if episode_start is None else episode_start
        return torch.tensor(start, dtype=torch.float32)
