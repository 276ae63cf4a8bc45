"""The shipped entries of issue 22 (PPO-hist, PPO-residual, RPPO-hist): loaded without
unpickling, their batch twins give the scalar loop's episodes on AMRTrack-v1.
"""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

from amr_gym.baselines.batched import BatchPPO, BatchRecurrent, as_batch  # noqa: E402
from amr_gym.baselines.learned import SHIPPED, RecurrentPolicy  # noqa: E402
from amr_gym.baselines.loader import load_entry  # noqa: E402
from amr_gym.baselines.ppo import PPOPolicy  # noqa: E402
from amr_gym.baselines.residual import BatchResidual, ResidualPolicy  # noqa: E402
from amr_gym.baselines.sb3_zip import load_safe  # noqa: E402
from amr_gym.bench.batched import run_batched  # noqa: E402
from amr_gym.bench.evaluation import run_episodes  # noqa: E402

ENTRIES = {
    "PPO-hist": (PPOPolicy, BatchPPO),
    "PPO-residual": (ResidualPolicy, BatchResidual),
    "RPPO-hist": (RecurrentPolicy, BatchRecurrent),
}
KWARGS = {"measurement_noise_px": 1.0, "start_offset_px": 10.0, "max_episode_steps": 300}


@pytest.mark.parametrize("name", list(ENTRIES))
def test_shipped_zip_loads_as_data_with_its_config(name):
    scalar_class, twin_class = ENTRIES[name]
    model = load_safe(SHIPPED[name])
    assert model.amr_training["env_id"] == "AMRTrack-v1"
    assert model.amr_training["train_tracks"].startswith("V2_TRAIN_TRACKS")
    entry = load_entry(name)
    assert type(entry.controller) is scalar_class and entry.name == name
    assert type(as_batch(entry.controller)) is twin_class
    assert SHIPPED[name].stat().st_size < 200_000  # no optimiser state


@pytest.mark.parametrize("name", list(ENTRIES))
def test_batch_twin_gives_the_scalar_episodes(name):
    """Same steps, ends and laps; scores to float32 rounding of the network (the twin
    calls predict once for the batch), on a shifted robot too (total latency 4); 300
    steps per episode (a third of a lap) keep it short.
    """
    from amr_gym.plants.conditions import Conditions

    controller = load_entry(name).controller
    episodes = [("sbend-2000", 0), ("hairpin-2001", 3)]
    for extra in ({}, {"conditions": Conditions(extra_latency_frames=(2, 2))}):
        kwargs = {**KWARGS, **extra}
        batched = [
            ep.row
            for ep in run_batched(
                controller, episodes, name=name, env_kwargs=kwargs, env_id="AMRTrack-v1"
            )
        ]
        scalar = run_episodes(
            controller, episodes, name=name, env_id="AMRTrack-v1", env_kwargs=kwargs
        )
        for b, s in zip(batched, scalar, strict=True):
            assert (b["steps"], b["end"], b["completed"]) == (s["steps"], s["end"], s["completed"])
            assert b["rms_error_px"] == pytest.approx(s["rms_error_px"], rel=1e-5)
