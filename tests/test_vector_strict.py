"""The native vector env refuses every action, seed and call the scalar env refuses, with
the same messages, and answers call / get_attr / set_attr as SyncVectorEnv (issue 23,
item 1)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from numpy.testing import assert_array_equal

import amr_gym  # noqa: F401  (registers the env)
from amr_gym.envs.amr_track import AMRTrackEnv
from amr_gym.envs.amr_track_vector import AMRTrackVectorEnv

#: Every action tests/test_strict_inputs.py shows the scalar env refusing.
SCALAR_BAD = [
    None,
    "1.0",
    b"3.0",
    True,
    np.True_,
    np.array([True]),
    [True],
    ["1.0"],
    np.array([1.0], dtype=object),
    np.ma.masked_array([1.0], mask=[True]),
    np.ma.masked_array([1.0], mask=[False]),
    np.datetime64(5, "s"),
    np.array([5], dtype="timedelta64[s]"),
    np.timedelta64(5, "s"),
    1 + 2j,
    np.array([1.0 + 0j]),
    range(1),
    {"dv": 1.0},
    np.array([[1.0]]),
    np.zeros(2, np.float32),
    np.array([np.nan], np.float32),
    float("inf"),
    10**400,
]


@pytest.fixture(scope="module")
def scalar():
    env = AMRTrackEnv(plant="identified", track="oval")
    env.reset(seed=0)
    return env


@pytest.fixture
def vector():
    env = AMRTrackVectorEnv(num_envs=3, plant="identified", track="oval")
    env.reset(seed=0)
    return env


def _scalar_error(env, action):
    with pytest.raises((TypeError, ValueError)) as caught:
        env.step(action)
    return caught.value


@pytest.mark.parametrize("action", SCALAR_BAD, ids=lambda a: f"{type(a).__name__}:{a!r}"[:40])
def test_a_sub_envs_action_is_refused_with_the_scalar_message(scalar, vector, action):
    want = _scalar_error(scalar, action)
    batch = [[0.0], action, [0.0]]
    with pytest.raises(type(want)) as got:
        vector.step(batch)
    assert str(got.value) == f"{want} for sub-env 1"


@pytest.mark.parametrize(
    "actions, error, match",
    [
        (np.array([["1.0"]] * 3), TypeError, "action must be a real number.*dtype <U3.*sub-env 0"),
        ([["1.0"]] * 3, TypeError, "action must be a real number.*sub-env 0"),
        (np.ones((3, 1), dtype=bool), TypeError, "dtype bool.*for sub-env 0"),
        ([[True]] * 3, TypeError, "dtype bool.*for sub-env 0"),
        (np.zeros((3, 1), dtype=object), TypeError, "dtype object.*for sub-env 0"),
        (np.full((3, 1), np.datetime64(5, "s")), TypeError, "datetime64"),
        (np.full((3, 1), np.timedelta64(5, "s")), TypeError, "timedelta64"),
        # A (3,) batch is taken row by row: numpy's timedelta64 scalar subclasses
        # np.signedinteger, and was once taken as a number (found by the fuzz test).
        (np.array([1, 1, 1], dtype="timedelta64[M]"), TypeError, "timedelta64.*sub-env 0"),
        ([np.timedelta64(1, "s")] * 3, TypeError, "timedelta64.*sub-env 0"),
        (np.full((3, 1), 1.0 + 0j), TypeError, "complex128.*for sub-env 0"),
        (np.ma.masked_array(np.zeros((3, 1))), TypeError, "actions must not be a masked array"),
        (None, TypeError, r"actions must be an array of shape \(3, 1\).*got NoneType"),
        ("0.0", TypeError, r"actions must be an array of shape \(3, 1\).*got str"),
        (0.0, TypeError, r"actions must be an array of shape \(3, 1\).*got float"),
        (range(3), TypeError, "got range"),
        (np.zeros((3, 2)), ValueError, r"actions must have shape \(3, 1\).*got \(3, 2\)"),
        (np.zeros((1, 3)), ValueError, r"actions must have shape \(3, 1\).*got \(1, 3\)"),
        (np.float64(1.0), TypeError, r"actions must be an array of shape \(3, 1\)"),
        ([[1.0], [1.0, 2.0], [1.0]], ValueError, r"action must have shape \(1,\).*sub-env 1"),
        ([[1.0], [1.0]], ValueError, r"actions must have shape \(3, 1\).*ragged|\(2, 1\)"),
        (np.full((3, 1), np.inf), ValueError, "action must be finite, got inf for sub-env 0"),
    ],
)
def test_bad_batches_are_refused(vector, actions, error, match):
    with pytest.raises(error, match=match):
        vector.step(actions)


def test_a_refused_batch_leaves_the_episode_as_it_was(vector):
    twin = AMRTrackVectorEnv(num_envs=3, plant="identified", track="oval")
    twin.reset(seed=0)
    with pytest.raises(TypeError):
        vector.step(np.array([["1"]] * 3))
    a, b = vector.step(np.full((3, 1), 0.5)), twin.step(np.full((3, 1), 0.5))
    assert_array_equal(a[0], b[0])
    assert_array_equal(a[1], b[1])


@pytest.mark.parametrize(
    "actions",
    [
        np.full((3, 1), 0.5, np.float32),
        np.full(3, 0.5),
        [[0.5]] * 3,
        [0.5, 0.5, 0.5],
        np.full((3, 1), 1, np.int8) * 0.5,
        [np.float32(0.5), 0.5, np.array([0.5])],
    ],
)
def test_every_real_batch_is_the_same_dv(actions):
    outs = []
    for act in (np.full((3, 1), 0.5, np.float32), actions):
        env = AMRTrackVectorEnv(num_envs=3, plant="identified", track="oval")
        env.reset(seed=0)
        outs.append(env.step(act))
    assert_array_equal(outs[0][0], outs[1][0])
    assert_array_equal(outs[1][4]["dv"], [0.5] * 3)


@pytest.mark.parametrize(
    "seed, error, match",
    [
        (True, TypeError, "seed must be None, an integer >= 0 or a list of 3 seeds.*bool True"),
        (np.True_, TypeError, "got bool"),
        ((1, 2, 3), TypeError, "got tuple"),
        (np.arange(3), TypeError, "got ndarray"),
        (1.0, TypeError, "got float 1.0"),
        ("3", TypeError, "got str '3'"),
        (-1, TypeError, "got int -1"),
        ([0, True, 2], TypeError, r"seed\[1\] must be None or an integer >= 0, got bool True"),
        ([0, 1.5, 2], TypeError, r"seed\[1\] .*got float 1.5"),
        ([0, -1, 2], TypeError, r"seed\[1\] .*got int -1"),
        ([0, 1], ValueError, r"a list of seeds needs one per sub-env \(3\), got 2"),
    ],
)
def test_bad_seeds_are_refused(vector, seed, error, match):
    with pytest.raises(error, match=match):
        vector.reset(seed=seed)


@pytest.mark.parametrize("seed", [True, np.True_, -1, 1.0, "3", (1,)])
def test_the_scalar_env_refuses_them_too(seed):
    with pytest.raises(TypeError, match="seed must be None or an integer >= 0"):
        AMRTrackEnv(plant="identified").reset(seed=seed)


def test_numpy_integer_seeds_are_the_python_ones():
    obs = [AMRTrackEnv(plant="identified").reset(seed=s)[0] for s in (3, np.int64(3))]
    assert_array_equal(*obs)
    vec = [AMRTrackVectorEnv(num_envs=2, plant="identified") for _ in range(2)]
    assert (
        vec[0].reset(seed=[3, None])[1]["s_m"].tolist()
        == vec[1].reset(seed=[np.uint8(3), None])[1]["s_m"].tolist()
    )
    assert vec[1].np_random_seed[0] == 3 and type(vec[1].np_random_seed[0]) is int


@pytest.mark.parametrize(
    "options, error, match",
    [
        ([("reset_mask", 1)], TypeError, "options must be None or a dict, got list"),
        ({"mask": 1}, ValueError, "unknown reset option.*'mask'; known options: reset_mask"),
        ({"reset_mask": [True] * 3}, TypeError, "numpy bool array, got list"),
        ({"reset_mask": np.zeros(3, bool)}, ValueError, "a True value"),
        ({"reset_mask": np.ones(2, bool)}, ValueError, r"shape \(3,\)"),
    ],
)
def test_bad_reset_options(vector, options, error, match):
    with pytest.raises(error, match=match):
        vector.reset(options=options)


# ------------------------------------------------------------------ lifecycle
def test_step_before_reset_says_so():
    env = AMRTrackVectorEnv(num_envs=2, plant="identified")
    with pytest.raises(gym.error.ResetNeeded, match=r"step\(\) before reset\(\): call reset"):
        env.step(np.zeros((2, 1)))


def test_a_closed_vector_env_refuses_like_the_scalar_env(vector):
    scalar = AMRTrackEnv(plant="identified", track="oval")
    scalar.reset(seed=0)
    scalar.close()
    vector.close()
    with pytest.raises(gym.error.ClosedEnvironmentError) as want:
        scalar.step(np.zeros(1))
    with pytest.raises(gym.error.ClosedEnvironmentError) as got:
        vector.step(np.zeros((3, 1)))
    assert str(got.value) == str(want.value).replace("AMRTrackEnv", "AMRTrackVectorEnv")
    for call in (
        lambda: vector.call("laps"),
        lambda: vector.get_attr("laps"),
        lambda: vector.set_attr("level", 1),
    ):
        with pytest.raises(gym.error.ClosedEnvironmentError, match="on a closed AMRTrackVector"):
            call()
    vector.reset(seed=0)  # as the scalar env: a new episode opens it again
    assert not vector.closed
    assert vector.step(np.zeros((3, 1)))[0].shape == (3, 1)


# ------------------------------------------------------------------ call, get_attr, set_attr
@pytest.fixture
def pair():
    """The native vector env and SyncVectorEnv of the same sub-envs, reset with seed 4."""
    kwargs = dict(num_envs=3, plant="identified", track="oval")
    native = gym.make_vec("AMRTrack-v0", vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec("AMRTrack-v0", vectorization_mode="sync", **kwargs)
    native.reset(seed=4)
    sync.reset(seed=4)
    return native, sync


def test_get_attr_and_call_answer_as_sync_vector_env(pair):
    native, sync = pair
    for name in ("np_random_seed", "laps", "start_offset_px", "measurement_noise_px"):
        assert native.get_attr(name) == sync.get_attr(name), name
        assert native.call(name) == sync.call(name), name
        assert isinstance(native.get_attr(name), tuple)
    assert [t.name for t in native.get_attr("track")] == [t.name for t in sync.get_attr("track")]
    gens = native.get_attr("np_random")
    assert [g.random() for g in gens] == [g.random() for g in sync.get_attr("np_random")]


def test_set_attr_as_sync_vector_env(pair):
    native, sync = pair
    for env in (native, sync):
        env.set_attr("level", [1, 2, 3])
        assert env.get_attr("level") == (1, 2, 3)
        env.set_attr("level", 7)
        assert env.call("level") == (7, 7, 7)
    for env in (native, sync):
        with pytest.raises(ValueError, match="Got `2` values for 3 environments"):
            env.set_attr("level", [1, 2])


def test_what_a_batch_cannot_do_is_refused_clearly(vector):
    with pytest.raises(AttributeError, match="has no attribute 'wind'"):
        vector.get_attr("wind")
    with pytest.raises(AttributeError, match="has no attribute '_state'"):
        vector.get_attr("_state")
    with pytest.raises(AttributeError, match=r"call\('reset'\): the sub-envs are rows of arrays"):
        vector.call("reset")
    with pytest.raises(AttributeError, match="cannot set 'laps' on the sub-envs"):
        vector.set_attr("laps", 2)
    with pytest.raises(AttributeError, match="cannot set 'np_random' on the sub-envs"):
        vector.set_attr("np_random", None)
    with pytest.raises(ValueError, match="public attribute name"):
        vector.set_attr("_phase", "running")
    with pytest.raises(TypeError, match="attribute name must be a str"):
        vector.get_attr(3)
