"""world_from_info is strict and versioned (issue 23, item 2): every field required,
typed and range-checked, unknown fields refused, the error naming the field, the value
and what is allowed; a world recorded in format 1 replays."""

from __future__ import annotations

import copy
import json
from dataclasses import fields
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import amr_gym  # noqa: F401  (registers the env)
from amr_gym.plants import RobotParameters
from amr_gym.plants.conditions import FORMAT_VERSION, PRESETS, World, world_from_info
from amr_gym.world.camera import CameraParameters
from amr_gym.world.friction import FrictionPatch

#: ``info["conditions"]`` of ``gym.make("AMRTrack-v0", conditions="randomized")
#: .reset(seed=3)``, recorded in format 1 (amr-gym 0.2).
RECORDED = Path(__file__).parent / "data" / "world_format_v1.json"
PATCH = {"x": 1.0, "y": 0.5, "heading": 0.3, "length": 1.0, "width": 1.0, "mu_scale": 0.1}


@pytest.fixture(scope="module")
def recorded():
    return json.loads(RECORDED.read_text())


@pytest.fixture
def info(recorded):
    out = copy.deepcopy(recorded)
    out["friction_patches"] = [dict(PATCH)]
    return out


def test_a_recorded_world_replays_exactly(recorded):
    world = world_from_info(recorded)
    assert json.loads(json.dumps(world.to_info())) == recorded
    _, today = gym.make("AMRTrack-v0", conditions="randomized").reset(seed=3)
    assert world == world_from_info(today)
    assert recorded["format_version"] == FORMAT_VERSION == 1


@pytest.mark.parametrize("preset", ["randomized", "shifted"])
def test_every_drawn_world_round_trips_through_json(preset):
    for seed in range(5):
        world = PRESETS[preset].draw(np.random.default_rng(seed))
        assert world_from_info(json.loads(json.dumps(world.to_info()))) == world


def test_a_world_with_patches_round_trips():
    world = World(RobotParameters(), friction_patches=(FrictionPatch(**PATCH),))
    assert world_from_info({"conditions": json.loads(json.dumps(world.to_info()))}) == world


def test_an_info_of_amr_gym_0_2_without_a_version_replays(recorded):
    old = {k: v for k, v in recorded.items() if k != "format_version"}
    assert world_from_info(old) == world_from_info(recorded)


@pytest.mark.parametrize(
    "version, match",
    [
        (2, "'format_version'\\] is 2; this amr-gym reads format_version 1: recorded by a later"),
        (0, "is 0; this amr-gym reads format_version 1$"),
        ("1", "is '1'"),
        (True, "is True"),
        (None, "is None"),
    ],
)
def test_other_format_versions_are_refused_by_name(recorded, version, match):
    with pytest.raises(ValueError, match=match):
        world_from_info({"conditions": recorded | {"format_version": version}})


def _paths():
    out = [(f.name,) for f in fields(World)]
    out += [("robot", f.name) for f in fields(RobotParameters)]
    out += [("camera", f.name) for f in fields(CameraParameters)]
    out += [("friction_patches", 0, f.name) for f in fields(FrictionPatch)]
    return out


def _at(info, path):
    node = info
    for key in path[:-1]:
        node = node[key]
    return node


@pytest.mark.parametrize("path", _paths(), ids=lambda p: ".".join(map(str, p)))
def test_every_field_is_required(info, path):
    del _at(info, path)[path[-1]]
    with pytest.raises(ValueError, match=rf"missing {path[-1]}\b.*every field is required"):
        world_from_info(info)


def test_the_issues_example_is_refused(recorded):
    # Dropping robot.nominal_speed used to replay at the default speed (first observation
    # 94.2 px instead of 137.9) without a word.
    bad = copy.deepcopy(recorded)
    del bad["robot"]["nominal_speed"]
    with pytest.raises(ValueError, match=r"info\['conditions'\]\['robot'\]: missing nominal_speed"):
        world_from_info({"conditions": bad})


@pytest.mark.parametrize("where", [(), ("robot",), ("camera",), ("friction_patches", 0)])
def test_unknown_fields_are_refused(info, where):
    node = info
    for key in where:
        node = node[key]
    node["wind"] = 1.0
    with pytest.raises(ValueError, match="unknown 'wind'"):
        world_from_info(info)


@pytest.mark.parametrize(
    "path, value, match",
    [
        (("member",), "x", "member must be None or an integer >= 0, got 'x'"),
        (("member",), float("nan"), "member must be None or an integer >= 0, got nan"),
        (("member",), -5, "member must be None or an integer >= 0, got -5"),
        (("member",), True, "got True"),
        (("asymmetry",), float("nan"), r"asymmetry must be a number in \[-0.5, 0.5\], got nan"),
        (("battery_start",), "1", "battery_start must be a number"),
        (("seed",), -1, "seed must be an integer >= 0, got -1"),
        (("seed",), 1.5, "seed must be an integer >= 0, got 1.5"),
        (("disturbances",), [], "unknown disturbances \\[\\]: expected None or one of"),
        (("disturbances",), "fog", "unknown disturbances 'fog'"),
        (("robot",), None, r"\['robot'\] must be a dict of the RobotParameters fields, got None"),
        (("robot",), {}, r"\['robot'\]: missing wheel_base"),
        (("camera",), [], "must be a dict of the CameraParameters fields, got list"),
        (("friction_patches",), "wet", "friction_patches must be a list of dicts"),
        (("friction_patches", 0), 1, r"\['friction_patches'\]\[0\] must be a dict"),
        (("robot", "nominal_speed"), -5, r"\['robot'\]: nominal_speed must be a positive"),
        (("robot", "latency_frames"), 1.0, "latency_frames must be an integer"),
        (("camera", "width_px"), 8, "width_px must be an integer >= 16"),
        (("friction_patches", 0, "mu_scale"), 2.0, "mu_scale"),
    ],
)
def test_bad_values_name_the_field_the_value_and_what_is_allowed(info, path, value, match):
    _at(info, path)[path[-1]] = value
    with pytest.raises(ValueError, match=match):
        world_from_info(info)


@pytest.mark.parametrize("info", [None, [], "x", 5, {"conditions": None}, {"conditions": []}])
def test_what_is_not_a_dict_is_refused(info):
    with pytest.raises(TypeError, match="dict"):
        world_from_info(info)


def test_none_is_allowed_where_the_world_allows_it(recorded):
    loose = recorded | {"camera": None, "member": None, "disturbances": None}
    world = world_from_info(loose)
    assert world.camera is None and world.member is None and world.disturbances is None
