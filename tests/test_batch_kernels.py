"""The batch kernels' two compilations (:mod:`amr_gym.plants._batch_kernels`): one Python
function each, compiled on numba's threads and in one thread, with the same numbers."""

import numba
import numpy as np
import pytest

from amr_gym.envs.amr_track_vector_v1 import AMRTrackV1VectorEnv
from amr_gym.plants import _batch_kernels as bk
from amr_gym.plants.conditions import Conditions

TWINS = [
    (bk.kinematic_step, bk.kinematic_step_serial),
    (bk.identified_step, bk.identified_step_serial),
]


@pytest.mark.parametrize(("threaded", "serial"), TWINS)
def test_the_serial_twin_is_compiled_apart(threaded, serial):
    """Same Python body, ``parallel`` only in the threaded one, and each its own entry in
    numba's on-disk cache (one shared entry would hand one the other's machine code)."""
    assert threaded.py_func.__code__ is serial.py_func.__code__
    assert threaded.targetoptions.get("parallel") is True
    assert not serial.targetoptions.get("parallel")
    if threaded._cache._enabled:  # no cache where numba finds no writable directory
        index = threaded._cache._cache_file._index_name
        assert index != serial._cache._cache_file._index_name
        assert serial.py_func.__qualname__ == f"{threaded.py_func.__qualname__}_serial"


def test_identified_serial_and_threaded_agree_under_conditions_on_v1():
    """A drawn robot per episode (the identified plant's rows change at each reset) and
    its noise: one kernel thread and two give the same trajectories, bit for bit."""
    threads = min(2, numba.config.NUMBA_NUM_THREADS)
    conditions = Conditions(
        robots="ensemble", speed_scale=(0.9, 1.1), measurement_noise_px=(0.5, 3.0)
    )
    outs = []
    for num_threads in (1, threads):
        env = AMRTrackV1VectorEnv(
            num_envs=5, plant="identified", track=["oval", "generated-2"],
            conditions=conditions, start_offset_px=10.0, max_episode_steps=120,
            num_threads=num_threads,
        )  # fmt: skip
        obs, _ = env.reset(seed=5)
        rows, ends = [obs.copy()], 0
        for k in range(300):
            action = np.full((5, 1), 0.4 * np.sin(0.04 * k), dtype=np.float32)
            obs, reward, terminated, truncated, info = env.step(action)
            rows += [obs.copy(), reward.copy(), terminated.copy(), truncated.copy()]
            rows.append(info["s_m"].copy())
            ends += int((terminated | truncated).sum())
        outs.append(rows)
        assert ends >= 10  # episodes ended and restarted with new robots
    assert all(np.array_equal(a, b) for a, b in zip(*outs, strict=True))
