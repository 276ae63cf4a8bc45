"""Training of the issue-22 entries (amr_gym.train.dr): configs, splits, a tiny run."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("stable_baselines3")

from amr_gym.baselines.residual import ResidualConfig, ResidualPolicy  # noqa: E402
from amr_gym.bench import protocol_v2  # noqa: E402
from amr_gym.plants.conditions import Conditions  # noqa: E402
from amr_gym.train import dr  # noqa: E402

CONFIGS = sorted(dr.CONFIGS.glob("*.json"))
DR_CONFIGS = [p for p in CONFIGS if p.stem in ("ppo_hist", "ppo_residual", "rppo_dr", "rppo_hist")]


def test_conditions_are_parsed_from_json_and_checked():
    c = dr.conditions_of({"robots": "ensemble", "extra_latency_frames": [0, 3]})
    assert c == Conditions(robots="ensemble", extra_latency_frames=(0, 3))
    assert dr.conditions_of([{}, "nominal"]) == [Conditions(), "nominal"]
    with pytest.raises(ValueError, match="unknown conditions field.*: latency"):
        dr.conditions_of({"latency": [0, 3]})
    with pytest.raises(ValueError, match="extra_latency_frames"):
        dr.conditions_of({"extra_latency_frames": [3, 0]})
    with pytest.raises(ValueError, match="conditions must be a preset name"):
        dr.conditions_of(3)


@pytest.mark.parametrize("path", DR_CONFIGS, ids=lambda p: p.stem)
def test_committed_configs_train_on_v2_training_tracks_only(path):
    """Training tracks come from v2's training split; none is a validation track or a
    track of protocol v3's tiers.
    """
    from amr_gym.bench.protocols import protocol_by_name

    config = json.loads(path.read_text(encoding="utf-8"))
    dr.features_of(config)
    dr.env_kwargs(config)
    tracks = set(dr.train_tracks(config))
    assert tracks <= set(protocol_v2.V2_TRAIN_TRACKS)
    v3 = protocol_by_name("v3")
    tested = {t for blocks in v3.blocks.values() for b in blocks for t, _ in b.episodes}
    assert not tracks & tested
    assert not tracks & set(protocol_v2.V2_VALIDATION_TRACKS)
    val = dr.validation_tracks(int(config["eval"]["tracks"]))
    assert set(val) <= set(protocol_v2.V2_VALIDATION_TRACKS)
    assert {t.rsplit("-", 1)[0] for t in val} == set(protocol_v2.V2_TRAIN_FAMILIES)


def test_the_declared_distribution_spans_the_in_distribution_shifts():
    """The history entry's training worlds reach total latency 5 on the nominal robot,
    motor lag x3 and speed x1.3 (the issue's shifts the README labels in distribution).
    """
    config = json.loads((dr.CONFIGS / "ppo_hist.json").read_text(encoding="utf-8"))
    nominal = [c for c in dr.env_kwargs(config)["conditions"] if c.robots == "nominal"][0]
    assert 2 + nominal.extra_latency_frames[1] == 5
    assert nominal.motor_lag_scale[0] <= 3.0 <= nominal.motor_lag_scale[1]
    assert nominal.speed_scale[0] <= 1.3 <= nominal.speed_scale[1]


def test_the_recurrent_entry_trains_on_the_quick_robot_corner():
    """RPPO-hist's third world group is the nominal robot with only its speed drawn, so
    the validation world 'speed x1.3' (latency 2, lag x1, wheel base x1) is inside it; its
    first two groups are PPO-hist's."""
    hist = json.loads((dr.CONFIGS / "ppo_hist.json").read_text(encoding="utf-8"))
    rppo = json.loads((dr.CONFIGS / "rppo_hist.json").read_text(encoding="utf-8"))
    assert rppo["learner"] == "recurrent" and rppo["features"]["history"] == 4
    groups = dr.env_kwargs(rppo)["conditions"]
    assert groups[:2] == dr.env_kwargs(hist)["conditions"]
    third = groups[2]
    world = dr.VALIDATION_WORLDS["speed x1.3"]
    assert third.robots == "nominal" and third.speed_scale[0] <= 1.3 <= third.speed_scale[1]
    for field in ("motor_lag_scale", "wheel_base_scale", "extra_latency_frames"):
        assert getattr(third, field) == getattr(world, field), field


def test_validation_tracks_refuse_a_bad_count():
    with pytest.raises(ValueError, match=r"eval.tracks must be in \[1, 50\]"):
        dr.validation_tracks(0)


@pytest.mark.slow
def test_a_tiny_residual_run_writes_a_loadable_entry(tmp_path):
    """512 steps (about a minute on the shared machine: env builds, validation episodes):
    the run's files, the selected checkpoint as a residual entry loaded
    without unpickling, and its validation rows.
    """
    from amr_gym.baselines.loader import load_entry
    from amr_gym.train.ppo import load_config

    config = load_config(
        dr.CONFIGS / "ppo_residual.json",
        [
            "n_envs=4",
            "total_timesteps=512",
            "eval_every=256",
            "eval.tracks=1",
            'eval.worlds=["nominal", "latency 5"]',
            "env.max_episode_steps=100",
            "env.train_tracks=1",
            "ppo.n_steps=64",
            "ppo.batch_size=64",
        ],
    )
    summary = dr.train(config, tmp_path, progress_bar=False)
    assert summary["timesteps"] == 512
    for name in ("config.json", "eval.csv", "best_model.zip", "model.zip", "curve.png"):
        assert (tmp_path / name).is_file()
    entry = load_entry(f"res={tmp_path / 'best_model.zip'}")
    assert isinstance(entry.controller, ResidualPolicy)
    assert entry.controller.config == ResidualConfig(
        history=8, residual_limit_v=0.3, action_limit_v=1.0, integral_decay=0.98
    )
    rows = (tmp_path / "eval.csv").read_text(encoding="utf-8").splitlines()
    assert len(rows) == 3 and "lap_eq[latency 5]" in rows[0]
    with pytest.raises(ValueError, match="eval.worlds: unknown or no world"):
        dr.validation_worlds({"eval": {"worlds": ["latency 9"]}})


def test_shift_table_reports_laps_and_median_rms_per_entry():
    from amr_gym.train import dr_report

    rows = [
        {"policy": p, "shift": s, "completed": c, "rms_error_px": e}
        for s in dr_report.SHIFTS
        for p, c, e in (("A", True, 10.0), ("A", False, 30.0), ("A", True, 20.0), ("B", True, 5.0))
    ]
    table = dr_report.shift_table(rows).splitlines()
    assert table[0] == "| shift | A | B |"
    assert table[2] == "| nominal (latency 2) | 67 / 20.0 | 100 / 5.0 |"
    assert len(table) == 2 + len(dr_report.SHIFTS)


def test_shifts_are_the_issues_and_run_on_test_tracks_never_trained_on():
    from amr_gym.train import dr_report

    s = dr_report.SHIFTS
    assert s["total latency 5"].extra_latency_frames == (3, 3)  # nominal robot: 2 + 3
    assert s["lag x2 + latency 4"].motor_lag_scale == (2.0, 2.0)
    tracks = dr_report.shift_tracks()
    assert len(tracks) == 20 and all(int(t.rsplit("-", 1)[1]) >= 4000 for t in tracks)
    config = json.loads((dr.CONFIGS / "ppo_hist.json").read_text(encoding="utf-8"))
    assert not set(tracks) & set(dr.train_tracks(config))
