"""SB3 policies on a batch of episodes, every row's action bit for bit the one a batch of
one gives (the scalar loop's), at a fraction of
:class:`~amr_gym.baselines.batched.PerEpisode`'s cost.

A float32 network run on a batch rounds otherwise than on one row wherever the kernel's
summation order depends on the batch size (a matrix product blocks the batch rows with
the output positions), and the whole pixels of the raster camera amplify that into
different trajectories (:class:`~amr_gym.baselines.batched.PerEpisode`). Not every layer
does, and a layer that does can often be computed otherwise:

- an element-wise layer (``Tanh``, ``ReLU``, ``Flatten``), a convolution whose kernel
  works image by image, and the LSTM of sb3-contrib's policies (this machine's torch
  runs it per sequence) give each row its batch-of-one result on the whole batch;
- a ``Linear`` layer on the batch does not (one ``addmm`` over the rows), but one
  matrix product per row, all in one batched call (``baddbmm`` of the ``(1, in)`` rows
  with the weight), runs the kernel of a batch of one on each row, and gives its result
  (64-wide hidden layers here); so does a convolution as the product of its weight with
  each image's ``unfold`` ed columns (PPO-CNN's third convolution here);
- what neither form reproduces (here the 64-to-1 action layer, whose batch of one takes
  a dot-product kernel) runs row by row.

Which layers take which form is this machine's torch build's and CPU's (here: MKL on an
AMD EPYC, AVX-512); another may take fewer batch forms, never a different action.

:class:`ExactBatchModel` runs the actor's layers in order (the feature extractor's, the
LSTM for a recurrent policy, the policy net, the action net), each in the first of those
three forms that gives every row exactly what the row alone gives. Which form a layer
takes is measured, not assumed: for each batch size (and torch thread count, and for the
LSTM whether an episode starts) each layer's batch forms are compared, bit for bit, with
its rows one at a time on random batches of :data:`PROBE_ROWS` rows in all
(:meth:`ExactBatchModel.measure`).
The kernels a layer runs depend on the shapes and the thread count, not on the values;
but two summation orders often round alike (the 64-to-1 action layer's batch of 3 gives
every row its own result on about half of random batches), so the live batch (a first
step's features are mostly zeros) would not do. ``tests/test_exact_batch.py`` checks
whole episodes against the scalar loop, and the parity tests every network entry's rows.

:func:`exact_twin` gives a network entry's batch twin
(:mod:`amr_gym.baselines.batched`) this model in place of its batch ``predict``, so its
features (computed for the batch as its scalar twin computes them for one episode) meet
exact actions; :class:`ExactBatchCNN` is PPO-CNN's, with its frame stacks frames first
(newest frame in channel 0, the first frame repeated, as
:class:`~amr_gym.baselines.learned.ImageFeatures`), shifted in one array operation.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

#: Feature extractors whose ``forward`` is ``linear(cnn(x))``, two ``nn.Sequential`` s.
CHAINED_EXTRACTORS: tuple[str, ...] = ("SmallCNN", "NatureCNN")
#: The forms a layer can take on a batch, in the order they are tried.
BATCH, PRODUCTS, ROWS = "batch", "products", "rows"
#: Marks the recurrent policy's LSTM in :func:`actor_layers`' list.
LSTM = "lstm"
#: Rows (at least 4 batches of them) on which a batch form must give every row its
#: result alone: a form that holds by chance holds on a random batch less often the
#: larger the batch (the action layer: about half the batches of 2 or 3 rows, 2 % of 4,
#: none of 8 in 500), so a small batch takes many probes and a large one few.
PROBE_ROWS = 512


def actor_layers(policy: Any) -> list | None:
    """The modules the deterministic action of ``policy`` runs through, in order (the
    string :data:`LSTM` where a recurrent policy's ``lstm_actor`` runs), or None if its
    feature extractor or policy net is not a known chain.
    """
    from torch import nn

    extractor = policy.pi_features_extractor
    if type(extractor).__name__ in CHAINED_EXTRACTORS:
        parts = [getattr(extractor, "cnn", None), getattr(extractor, "linear", None)]
    elif type(extractor).__name__ == "FlattenExtractor":
        parts = [nn.Sequential(extractor.flatten)]
    else:
        return None
    net = getattr(policy.mlp_extractor, "policy_net", None)
    layers: list = []
    for part in parts:
        if not isinstance(part, nn.Sequential):
            return None
        layers += list(part)
    if hasattr(policy, "lstm_actor"):
        if not isinstance(policy.lstm_actor, nn.LSTM):
            return None
        layers.append(LSTM)
    if not isinstance(net, nn.Sequential):
        return None
    return [*layers, *net, policy.action_net]


def model_supports(model: Any) -> bool:
    """Whether :class:`ExactBatchModel` computes ``model``'s deterministic actions (an SB3
    actor-critic policy that :mod:`amr_gym.baselines.forward` serves, not in training
    mode, with known layer chains).
    """
    from amr_gym.baselines import forward

    policy = getattr(model, "policy", None)
    return (
        policy is not None
        and forward.supports(policy)
        and not policy.training
        and actor_layers(policy) is not None
    )


#: The measured forms of each policy (:attr:`ExactBatchModel.forms`), while it lives.
_FORMS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _has_products(layer: Any) -> bool:
    """Whether :func:`_products` computes ``layer`` (a ``Linear``, or a ``Conv2d`` with
    one group and zero padding given as numbers).
    """
    from torch import nn

    if isinstance(layer, nn.Linear):
        return True
    return (
        isinstance(layer, nn.Conv2d)
        and layer.groups == 1
        and layer.padding_mode == "zeros"
        and not isinstance(layer.padding, str)
    )


def _products(layer: Any, x: Any) -> Any:
    """``layer(x[i:i+1])`` for every row as one batched call of one matrix product per
    row, the kernel of a batch of one: ``(1, in) @ (in, out)`` for a ``Linear`` (plus the
    bias, as ``addmm`` adds it), ``weight (out, in k k) @ columns (in k k, positions)``
    of the row's image (``unfold``) for a ``Conv2d``.
    """
    import torch
    import torch.nn.functional as F
    from torch import nn

    n = len(x)
    if isinstance(layer, nn.Conv2d):
        out = layer.out_channels
        padding = tuple(int(p) for p in layer.padding)  # numbers (_has_products)
        columns = F.unfold(
            x, layer.kernel_size, dilation=layer.dilation, padding=padding, stride=layer.stride
        )
        weight = layer.weight.reshape(out, -1).expand(n, out, columns.shape[1])
        if layer.bias is None:
            y = torch.bmm(weight, columns)
        else:
            bias = layer.bias[None, :, None].expand(n, out, columns.shape[2])
            y = torch.baddbmm(bias, weight, columns)
        size = []
        for i in (0, 1):
            span = layer.dilation[i] * (layer.kernel_size[i] - 1) + 1
            size.append((x.shape[2 + i] + 2 * padding[i] - span) // layer.stride[i] + 1)
        return y.reshape(n, out, *size)
    weight = layer.weight.t().expand(n, *layer.weight.t().shape)
    if layer.bias is None:
        return torch.bmm(x.unsqueeze(1), weight).squeeze(1)
    bias = layer.bias.expand(n, 1, layer.bias.shape[0])
    return torch.baddbmm(bias, x.unsqueeze(1), weight).squeeze(1)


class ExactBatchModel:
    """``predict`` of an SB3 model on a batch of observations, each row's action (and LSTM
    state) bit for bit what ``predict`` gives that row alone (module docstring).

    Args:
        model: an SB3 model (or :class:`~amr_gym.baselines.sb3_zip.SafeModel`) that
            :func:`model_supports` accepts.

    Raises:
        TypeError: the model is not one :func:`model_supports` accepts.
    """

    def __init__(self, model: Any) -> None:
        if not model_supports(model):
            raise TypeError(
                "expected an SB3 actor-critic policy in eval mode with a Gaussian action "
                "on a Box (no gSDE, no squashing) and a Flatten, "
                f"{' or '.join(CHAINED_EXTRACTORS)} feature extractor, got "
                f"{type(getattr(model, 'policy', model)).__name__}"
            )
        from stable_baselines3.common.preprocessing import preprocess_obs

        self.policy = model.policy
        self.layers: list = actor_layers(self.policy) or []
        self._preprocess = preprocess_obs
        self._space = tuple(self.policy.observation_space.shape)
        self._action_shape = tuple(self.policy.action_space.shape)
        self._low, self._high = self.policy.action_space.low, self.policy.action_space.high
        #: Each layer's form, by (batch size, torch threads, an episode starting); shared
        #: by every instance on the same policy (a leaderboard builds one per block).
        self.forms: dict[tuple[int, int, bool], list[str]] = _FORMS.setdefault(self.policy, {})

    @property
    def recurrent(self) -> bool:
        """Whether the policy carries an LSTM state."""
        return LSTM in self.layers

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, np.ndarray] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
        """The deterministic actions of ``n`` observations ``(n, *space)``, ``(n,
        *action_shape)`` clipped to the action box, and for a recurrent policy the new
        LSTM state ``(layers, n, hidden)`` numpy pair (None: zeros, as ``predict``).

        Raises:
            ValueError: a stochastic action was asked for, or the observations, state or
                episode starts have another shape (naming it).
        """
        import torch

        if not deterministic:
            raise ValueError("ExactBatchModel computes deterministic actions only")
        if self.policy.training:  # predict would switch it to eval mode first
            raise ValueError("the policy is in training mode: call policy.set_training_mode(False)")
        obs = np.asarray(observation)
        if obs.ndim != len(self._space) + 1 or obs.shape[1:] != self._space or not len(obs):
            want = ", ".join(map(str, self._space))
            raise ValueError(f"expected observations of shape (n, {want}), got {obs.shape}")
        n = len(obs)
        with torch.inference_mode():
            lstm = self._lstm_inputs(n, state, episode_start) if self.recurrent else None
            starting = lstm is not None and bool(lstm[1].any())
            key = (n, torch.get_num_threads(), starting)
            if key not in self.forms:
                self.forms[key] = self.measure(n, starting)
            x = self._tensor(obs)
            for k, layer in enumerate(self.layers):
                x, lstm = self._apply(layer, self.forms[key][k], x, lstm)
            actions = x.numpy().reshape((n, *self._action_shape))
        new_state = None if lstm is None else (lstm[0][0].numpy(), lstm[0][1].numpy())
        return np.clip(actions, self._low, self._high), new_state

    def _tensor(self, obs: np.ndarray) -> Any:
        """The observations as ``predict`` preprocesses them."""
        import torch

        x = torch.from_numpy(np.ascontiguousarray(obs))
        return self._preprocess(x, self.policy.observation_space, self.policy.normalize_images)

    def _lstm_inputs(self, n: int, state: Any, episode_start: Any) -> tuple:
        """The LSTM state and episode starts as the float32 tensors ``predict`` makes."""
        import torch

        shape = self._state_shape(n)
        if state is None:
            zeros = np.zeros(shape)
            state = (zeros, zeros)
        h, c = (torch.tensor(s, dtype=torch.float32) for s in state)
        if tuple(h.shape) != tuple(shape) or tuple(c.shape) != tuple(shape):
            raise ValueError(
                f"expected an LSTM state of two arrays of shape {tuple(shape)}, got "
                f"{tuple(h.shape)} and {tuple(c.shape)}"
            )
        start = np.zeros(n, dtype=np.bool_) if episode_start is None else episode_start
        starts = torch.tensor(np.asarray(start), dtype=torch.float32).reshape(-1)
        if len(starts) != n:
            raise ValueError(f"expected {n} episode starts, got {len(starts)}")
        return (h, c), starts

    def _state_shape(self, n: int) -> list[int]:
        """The LSTM state's shape for ``n`` episodes, ``(layers, n, hidden)``."""
        shape = list(self.policy.lstm_hidden_state_shape)
        shape[1] = n
        return shape

    def _apply(self, layer: Any, form: str, x: Any, lstm: Any) -> tuple:
        """``layer`` on the batch ``x`` in ``form`` (the LSTM state carried along)."""
        if layer == LSTM:
            (h, c), starts = lstm
            y, new = self._lstm(form, x, h, c, starts)
            return y, (new, starts)
        if form == BATCH:
            return layer(x), lstm
        if form == PRODUCTS:
            return _products(layer, x), lstm
        return _rows(layer, x), lstm

    def _lstm(self, form: str, x: Any, h: Any, c: Any, starts: Any) -> tuple:
        """sb3-contrib's ``_process_sequence`` on the batch, or on each row alone."""
        import torch

        run, module = self.policy._process_sequence, self.policy.lstm_actor
        if form == BATCH:
            return run(x, (h, c), starts, module)
        outs = [
            run(x[i : i + 1], (h[:, i : i + 1], c[:, i : i + 1]), starts[i : i + 1], module)
            for i in range(len(x))
        ]
        new = tuple(torch.cat([o[1][j] for o in outs], dim=1) for j in (0, 1))
        return torch.cat([o[0] for o in outs]), new

    def measure(self, n: int, starting: bool = False) -> list[str]:
        """Each layer's form for batches of ``n`` (with an episode starting in one row or
        more, for the LSTM): the first of ``batch``, ``products`` (a ``Linear`` or a
        ``Conv2d``, :func:`_products`) that gives every row of ``max(4, PROBE_ROWS / n)``
        random batches exactly its result alone (:data:`PROBE_ROWS`), else ``rows``. The
        probes are drawn from a fixed seed (the observation box's integers for images,
        normal floats otherwise, random LSTM states) and each layer is given the previous
        layer's rows: a form that holds by chance on a batch (the 64-to-1 action layer at
        n = 3 does on about half of them) fails one of them.
        """
        import torch

        if n < 2:
            return [ROWS] * len(self.layers)
        space = self.policy.observation_space
        rng = np.random.default_rng(0)
        held = [[BATCH, PRODUCTS] if _has_products(x) else [BATCH] for x in self.layers]
        for _ in range(max(4, -(-PROBE_ROWS // n))):
            if space.dtype == np.uint8:
                obs = rng.integers(0, 256, (n, *self._space)).astype(np.uint8)
            else:
                obs = rng.normal(0.0, 1.0, (n, *self._space)).astype(space.dtype)
            x, lstm = self._tensor(obs), None
            if self.recurrent:
                shape = self._state_shape(n)
                state = (rng.normal(0.0, 0.5, shape), rng.normal(0.0, 0.5, shape))
                starts = rng.random(n) < 0.5 if starting else np.zeros(n, dtype=np.bool_)
                if starting and not starts.any():
                    starts[rng.integers(n)] = True
                lstm = self._lstm_inputs(n, state, starts)
            for k, layer in enumerate(self.layers):
                rows, new = self._apply(layer, ROWS, x, lstm)
                for form in list(held[k]):
                    y, other = self._apply(layer, form, x, lstm)
                    same = torch.equal(y, rows)
                    if layer == LSTM:
                        pairs = zip(other[0], new[0], strict=True)
                        same = same and all(torch.equal(a, b) for a, b in pairs)
                    if not same:
                        held[k].remove(form)
                x, lstm = rows, new
        return [forms[0] if forms else ROWS for forms in held]


def _rows(layer: Any, x: Any) -> Any:
    """``layer`` on each row alone, the results stacked."""
    import torch

    return torch.cat([layer(x[i : i + 1]) for i in range(len(x))])


def exact_twin(controller: Any) -> Any | None:
    """The batch twin of a network entry whose every action is its scalar twin's bit for
    bit (its batch ``predict`` replaced by :class:`ExactBatchModel`; PPO-CNN's
    :class:`ExactBatchCNN`), or None if the entry has no such twin (the caller then runs
    it per episode).
    """
    from amr_gym.baselines.batched import NETWORK_TWINS, as_batch
    from amr_gym.baselines.learned import CNNPolicy

    model = getattr(controller, "model", None)
    if model is None or not model_supports(model):
        return None
    if type(controller) is CNNPolicy:
        return ExactBatchCNN(controller)
    twin = as_batch(controller)
    if twin is None or type(twin) not in NETWORK_TWINS or twin.model is not model:
        return None
    twin.model = ExactBatchModel(model)
    return twin


def supports(controller: Any) -> bool:
    """Whether :class:`ExactBatchCNN` computes ``controller``'s actions (a
    :class:`~amr_gym.baselines.learned.CNNPolicy` of exactly that type whose model
    :func:`model_supports` accepts).
    """
    from amr_gym.baselines.learned import CNNPolicy

    if type(controller) is not CNNPolicy:
        return False
    return model_supports(getattr(controller, "model", None))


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
        self.name = scalar.name
        self.config = scalar.features.config
        self.channels_first = scalar.channels_first
        self.model = ExactBatchModel(scalar.model)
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
        stack = self.observe(obs)
        rows = self._frames if self.channels_first else np.ascontiguousarray(stack)
        actions, _ = self.model.predict(rows)
        a = actions.reshape(len(rows), -1)[:, :1].astype(np.float64)
        return (np.clip(a, -1.0, 1.0) * self.config.action_limit_v).astype(np.float32)
