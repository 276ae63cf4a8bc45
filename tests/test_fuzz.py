"""Fuzzing the env (issue 10): 1,008,000 steps over both plants, every built-in track, both
observation modes and every centroid method, under random and adversarial actions, with
zero anomalies.

An anomaly is an observation outside its space or of the wrong dtype or shape, a
non-finite reward or info value, reward terms that do not sum to the reward, the info keys
changing, a bad action accepted, or any exception other than the documented ones (a
``TypeError`` / ``ValueError`` for an action that is not a finite real number,
``ResetNeeded`` for a step after termination).

The split (per track, times the three built-in tracks), chosen so that the whole runs in a
few minutes on one core: the identified plant 200,000 steps; the kinematic plant's fast
centroid 120,000; the raster centroid 8,000, the threshold centroid 4,000 and the image
observation 4,000 (these draw images, a hundred times the cost of a fast step). Episodes
end by termination or after a random length (a stand-in for the time limit), and each
episode draws its seed, start offset, measurement noise and one action policy:

- ``uniform``: dV uniform in [-8, 8] V (beyond the action bounds, clipped);
- ``bang``: +-3.5 V, switching at random;
- ``extreme``: values at the edges of float32 and float64 (+-3.4e38, +-1e300, 5e-324,
  -0.0), in every accepted container (float, int, numpy scalars, lists, 0-d arrays);
- ``lead``: the lead compensator plus noise, which drives whole laps (lap accounting,
  curves, the figure-8's crossing).

Rarely, a bad action (NaN, a string, a bool array, ...) is passed and must raise its
documented error and leave the episode running.
"""

from __future__ import annotations

import math
import zlib

import gymnasium as gym
import numpy as np
import pytest

from amr_gym.baselines.classical import LeadCompensator
from amr_gym.envs.amr_track import AMRTrackEnv
from amr_gym.world.tracks import BUILTIN_TRACKS

#: (kwargs, steps per track).
CONFIGS = [
    ({"plant": "identified"}, 200_000),
    ({"plant": "kinematic"}, 120_000),
    ({"plant": "kinematic", "centroid_method": "raster"}, 8_000),
    ({"plant": "kinematic", "centroid_method": "threshold"}, 4_000),
    ({"plant": "kinematic", "obs_mode": "image"}, 4_000),
]
FLOAT_INFO = (
    "centroid_px",
    "tracking_error_px",
    "lateral_error_m",
    "heading_error_rad",
    "s_m",
    "lap_progress",
    "total_progress",
    "dv",
)
EXTREMES = [3.4e38, -3.4e38, 1e300, -1e300, 5e-324, -0.0, 0.0, 3.5, -3.5, 3.5000001]
BAD_ACTIONS = [
    np.array([np.nan], np.float32),
    np.array([np.inf]),
    None,
    "0.0",
    b"1",
    True,
    np.array([True]),
    np.array([0.0], dtype=object),
    np.ma.masked_array([0.0], mask=[True]),
    np.datetime64(1, "s"),
    1j,
    range(1),
    np.zeros((1, 1)),
    np.zeros(3),
]


def test_fuzz_budget_is_a_million_steps():
    assert sum(steps for _, steps in CONFIGS) * len(BUILTIN_TRACKS) >= 1_000_000


def _extreme(rng: np.random.Generator):
    value = EXTREMES[rng.integers(len(EXTREMES))]
    wrap = rng.integers(6)
    if wrap == 0:
        return value
    if wrap == 1:
        return [value]
    if wrap == 2:
        return np.float64(value)
    if wrap == 3:
        return np.array(value)
    if wrap == 4:
        return np.array([int(np.clip(value, -1e18, 1e18))], np.int64)
    return np.array([value], np.float32) if abs(value) < 3.4e38 else np.array([value])


class _Fuzzer:
    """Drives one env and collects anomalies (strings)."""

    def __init__(self, env: AMRTrackEnv, seed: int) -> None:
        self.env = env
        self.rng = np.random.default_rng(seed)
        self.anomalies: list[str] = []
        self.keys: set | None = None
        self.terms: set | None = None

    def flag(self, what: str) -> None:
        if len(self.anomalies) < 20:
            self.anomalies.append(what)

    def check(self, obs, reward=0.0, terminated=False, truncated=False, info=None) -> None:
        space = self.env.observation_space
        if type(obs) is not np.ndarray or obs.dtype != space.dtype or obs.shape != space.shape:
            self.flag(f"obs {type(obs).__name__} {getattr(obs, 'dtype', None)}")
        elif obs.dtype == np.float32:
            v = float(obs[0])
            if not 0.0 <= v <= 320.0:
                self.flag(f"obs {v} outside [0, 320]")
        elif obs.min() < 0 or obs.max() > 255:
            self.flag("image obs outside [0, 255]")
        if type(reward) is not float or not math.isfinite(reward):
            self.flag(f"reward {reward!r}")
        if type(terminated) is not bool or truncated is not False:
            self.flag(f"terminated {terminated!r} truncated {truncated!r}")
        if self.keys is None:
            self.keys, self.terms = set(info), set(info["reward_terms"])
        if set(info) != self.keys or set(info["reward_terms"]) != self.terms:
            self.flag(f"info keys {sorted(info)}")
            return
        for key in FLOAT_INFO:
            if not math.isfinite(info[key]):
                self.flag(f"info[{key!r}] = {info[key]!r}")
        terms = info["reward_terms"]
        if sum(terms.values()) != reward or not all(map(math.isfinite, terms.values())):
            self.flag(f"reward terms {terms} do not sum to {reward}")
        if not all(math.isfinite(t) and t > 0 for t in info["lap_times"]):
            self.flag(f"lap times {info['lap_times']}")

    def episode(self, budget: int) -> int:
        env, rng = self.env, self.rng
        env.start_offset_px = float(rng.choice([0.0, rng.uniform(0.0, 159.0)]))
        env.measurement_noise_px = float(rng.choice([0.0, rng.uniform(0.0, 20.0)]))
        obs, info = env.reset(seed=int(rng.integers(2**31)))
        self.check(obs, info=info)
        policy = ("uniform", "bang", "extreme", "lead")[rng.integers(4)]
        lead, sign = LeadCompensator(), 1.0
        lead.reset()
        length = int(min(budget, rng.integers(50, 3000)))
        for k in range(length):
            if rng.random() < 0.002:
                self.bad_action()
            if policy == "uniform":
                action = np.array([rng.uniform(-8.0, 8.0)], np.float32)
            elif policy == "bang":
                sign = -sign if rng.random() < 0.1 else sign
                action = np.array([3.5 * sign], np.float32)
            elif policy == "extreme":
                action = _extreme(rng)
            else:
                centroid = info["centroid_px"] if self.env.obs_mode == "image" else obs[0]
                action = lead.act(np.array([centroid])) + rng.normal(0.0, 0.2)
            try:
                obs, reward, terminated, truncated, info = env.step(action)
            except Exception as exc:  # every exception here is an anomaly
                self.flag(f"{policy} step {k}: {type(exc).__name__}: {exc} for {action!r}")
                return k + 1
            self.check(obs, reward, terminated, truncated, info)
            if terminated:
                if rng.random() < 0.05:
                    self.step_after_end()
                return k + 1
        return length

    def bad_action(self) -> None:
        action = BAD_ACTIONS[self.rng.integers(len(BAD_ACTIONS))]
        try:
            self.env.step(action)
        except (TypeError, ValueError):
            return
        except Exception as exc:
            self.flag(f"bad action {action!r}: {type(exc).__name__}: {exc}")
            return
        self.flag(f"bad action {action!r} accepted")

    def step_after_end(self) -> None:
        try:
            self.env.step(np.array([0.0], np.float32))
        except gym.error.ResetNeeded:
            return
        except Exception as exc:
            self.flag(f"step after termination: {type(exc).__name__}: {exc}")
            return
        self.flag("step after termination accepted")


@pytest.mark.slow
@pytest.mark.parametrize("track", BUILTIN_TRACKS)
@pytest.mark.parametrize("kwargs, steps", CONFIGS, ids=lambda v: str(v))
def test_fuzz(kwargs, steps, track):
    env = AMRTrackEnv(track=track, **kwargs)
    seed = zlib.crc32(repr((track, sorted(kwargs.items()))).encode())
    fuzzer = _Fuzzer(env, seed=seed)
    done = 0
    while done < steps:
        done += fuzzer.episode(steps - done)
    assert done == steps
    assert not fuzzer.anomalies, "\n".join(fuzzer.anomalies)
