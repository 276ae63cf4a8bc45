"""An exact, fast ``predict`` for an SB3 policy, on one observation or a batch.

``model.predict(obs, deterministic=True)`` on one observation spends most of its time
outside the network (400 us a row for PPO-DR's 64 x 64 MLP here, against about 100 us
for its torch modules): it switches the policy to eval mode, copies and reshapes the
observation, checks its shape, builds a ``torch.distributions.Normal`` and converts the
LSTM state to numpy and back. :class:`ExactModel` keeps the ops that make the number and
drops the rest: :class:`Forward`, for an actor-critic policy with a diagonal Gaussian
(SB3's ``ActorCriticPolicy``, ``ActorCriticCnnPolicy``, sb3-contrib's
``RecurrentActorCriticPolicy``), on one observation or a batch of ``n``, runs

1. the observations as a tensor (``torch.from_numpy``, no copy) of shape ``(n, *space)``;
2. SB3's own ``preprocess_obs`` (``float()``, and ``/ 255.0`` for an image) and the
   policy's actor feature extractor;
3. for the recurrent policy, sb3-contrib's own ``_process_sequence`` on the LSTM state
   (``(layers, n, hidden)``, zeros if None) and ``episode_start`` (``n`` values, False
   if None) as the float32 tensors ``predict`` makes of them (the new state back as
   numpy, as ``predict`` returns it);
4. ``mlp_extractor.forward_actor`` and ``action_net``: the Gaussian's mean, which is the
   deterministic action;
5. numpy, ``np.clip`` to the action box, the batch axis dropped for one observation
   given without it, as ``predict`` does,

under ``torch.inference_mode`` (the kernels of ``no_grad``). These are the tensor
operations ``predict`` runs, on the same shapes, so the action is ``predict``'s bit for
bit (``tests/test_exact_forward.py``: every shipped zip, random and real observations,
whole episodes, batches of 1 to 64, one and two torch threads). On a batch that is
``predict`` on the same batch (whose float32 sums depend on the batch: the vector env's
one call per step on the fast centroid), at a quarter of its cost for a batch of 10
(57 against 242 us for PPO here). A shape ``predict`` would transpose or refuse, a
recurrent state or starts of another batch size, a stochastic action or a policy in
training mode are left to ``predict`` (:meth:`Forward.__call__` returns None).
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
    """The deterministic action of ``policy`` on one observation or a batch, bit for bit
    its ``predict``'s (module docstring).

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
        observation (shape the space's) or a batch (``(n, *space)``, ``n >= 1``) with
        ``deterministic=True``; None for anything else (the caller then runs ``predict``).
        """
        policy = self.policy
        if not deterministic or not isinstance(observation, np.ndarray) or policy.training:
            return None
        if observation.shape == self._space:
            vectorized, n = False, 1
        elif observation.ndim == len(self._space) + 1 and observation.shape[1:] == self._space:
            vectorized, n = True, observation.shape[0]
        else:
            return None
        if n < 1 or (self._recurrent and not self._recurrent_inputs(state, episode_start, n)):
            return None
        import torch

        with torch.inference_mode():
            arr = np.ascontiguousarray(observation).reshape((n, *self._space))
            x = torch.from_numpy(arr if arr.flags.writeable else arr.copy())
            pre = self._preprocess(x, policy.observation_space, policy.normalize_images)
            features = policy.pi_features_extractor(pre)
            if self._recurrent:
                features, lstm = policy._process_sequence(
                    features, self._state(state, n), self._starts(episode_start, n),
                    policy.lstm_actor,
                )  # fmt: skip
                state = (lstm[0].numpy(), lstm[1].numpy())
            mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
            actions = mean.numpy().reshape((-1, *self._action_shape))
        actions = np.clip(actions, self._low, self._high)
        return (actions if vectorized else actions.squeeze(axis=0)), state

    def _recurrent_inputs(self, state: Any, episode_start: Any, n: int) -> bool:
        """Whether ``state`` (None or a pair of ``(layers, n, hidden)`` arrays) and
        ``episode_start`` (None or ``n`` values) are what ``predict`` takes for ``n``
        observations; anything else is left to ``predict`` (and its errors).
        """
        layers, _, hidden = self.policy.lstm_hidden_state_shape
        if state is not None:
            if not (isinstance(state, tuple) and len(state) == 2):
                return False
            if any(np.shape(part) != (layers, n, hidden) for part in state):
                return False
        return episode_start is None or np.shape(episode_start) == (n,)

    def _state(self, state: Any, n: int = 1):
        """The LSTM state as the pair of float32 tensors ``predict`` makes of it."""
        import torch

        if state is None:  # predict's zeros: float64 numpy, then float32 tensors
            zeros = np.concatenate([np.zeros(self.policy.lstm_hidden_state_shape)] * n, axis=1)
            state = (zeros, zeros)
        return (
            torch.tensor(state[0], dtype=torch.float32),
            torch.tensor(state[1], dtype=torch.float32),
        )

    @staticmethod
    def _starts(episode_start: Any, n: int = 1):
        import torch

        start = np.array([False] * n) if episode_start is None else episode_start
        return torch.tensor(start, dtype=torch.float32)
