"""Run one loaded entry on a set of episodes (:func:`run_entry`: batched in the native
vector env where it can be, the scalar loop otherwise), check the entries' names
(:func:`check_names`), and name an entry that could not be scored (:class:`Failure`):
what the runner (:mod:`amr_gym.bench.runner`) of every protocol does with each entry.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from amr_gym.bench.protocol import ENV_ID, Protocol

#: The log that says which loop ran each entry on each block.
_log = logging.getLogger("amr_gym.bench.leaderboard")


@dataclass
class Failure:
    """An entry that could not be scored."""

    policy: str
    message: str


def run_entry(
    entry,
    protocol: Protocol,
    *,
    tick: Callable[[], None] | None = None,
    batched: bool = True,
    label: str | None = None,
) -> list[dict[str, Any]]:
    """Every episode of the protocol for one loaded entry, in this process; raises
    ``PolicyError``.

    With ``batched`` (the default), an entry that can act on a batch
    (:func:`amr_gym.bench.batched.can_batch`: P, lead, PID, LQG, feedforward, PPO, PPO-DR,
    RPPO, on the settings the vector env batches) runs all its episodes together in the
    native vector env (:func:`amr_gym.bench.batched.run_batched`): the same rows as the
    scalar loop, bit for bit for the classical entries; a network sums a batch in
    another order than one observation, so PPO's and RPPO's scores agree to about 1e-6
    relative (same steps, ends and laps). ``batched=False`` is the scalar loop. The
    logger ``amr_gym.bench.leaderboard`` says which path ran and why, one line (INFO)
    per call: ``"PPO-CNN on tier c: scalar loop (image observations are not batched)"``,
    the block named by ``label`` (default: the protocol's name).
    """
    from amr_gym.baselines.ppo import torch_threads
    from amr_gym.bench.batched import run_batched, scalar_reason
    from amr_gym.bench.evaluation import run_episodes, trained_on_warning

    message = trained_on_warning(entry.controller, str(protocol.plant), entry.name)
    if message is not None:
        import warnings

        warnings.warn(message, stacklevel=2)
    fields = {"source": entry.source, **protocol.row_fields()}
    env_id = getattr(protocol, "env_id", ENV_ID)
    reason = scalar_reason(entry.controller, protocol.env_kwargs) if batched else "batched=False"
    if reason is None and not _has_vector_env(env_id):
        reason = f"{env_id} has no native vector env"
    where = label or f"protocol {protocol.name}"
    n = len(protocol.episodes)
    if reason is None:
        _log.info("%s on %s: vector env (%d episodes batched)", entry.name, where, n)
    else:
        _log.info("%s on %s: scalar loop (%s)", entry.name, where, reason)
    with torch_threads(1):
        if reason is None:
            kwargs = {} if env_id == ENV_ID else {"env_id": env_id}
            episodes = run_batched(
                entry.controller,
                protocol.episodes,
                name=entry.name,
                env_kwargs=protocol.env_kwargs,
                **kwargs,
            )
            rows = [{**episode.row, **fields} for episode in episodes]
            for _ in rows:
                if tick is not None:
                    tick()
            return rows
        return run_episodes(
            entry.controller,
            protocol.episodes,
            name=entry.name,
            env_id=env_id,
            env_kwargs=protocol.env_kwargs,
            row_fields=fields,
            tick=tick,
        )


def _has_vector_env(env_id: str) -> bool:
    """Whether ``env_id`` is registered with a native vector env."""
    import gymnasium as gym

    import amr_gym  # noqa: F401  (registers the envs)

    return getattr(gym.spec(env_id), "vector_entry_point", None) is not None


def check_names(specs: Sequence[str]) -> list[str]:
    """The entries' names; raises ``EntryError`` for a name that would break the tables
    and ``ValueError`` for two entries of one name.
    """
    from amr_gym.baselines.loader import entry_name

    names = [entry_name(spec) for spec in specs]
    seen: dict[str, str] = {}
    for spec, name in zip(specs, names, strict=True):
        if name in seen:
            raise ValueError(
                f"two entries are named {name!r} ({seen[name]!r} and {spec!r}); "
                "rename one with NAME=SPEC"
            )
        seen[name] = spec
    return names
