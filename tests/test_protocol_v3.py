"""Protocol v3 as data: the privileged feasibility reference, deterministic task lists,
a world per task in tier (c), splits disjoint from every other split, the replacement
rule, and a reduced run through the one runner and report."""

import csv
import hashlib
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from amr_gym.bench import feasibility as fz
from amr_gym.bench import protocol_v2 as pv2
from amr_gym.bench import protocol_v3_data as pv3
from amr_gym.bench.protocol import TEST_TRACKS as V1_TEST
from amr_gym.bench.protocol import TRAIN_TRACKS as V1_TRAIN
from amr_gym.bench.protocol import VALIDATION_TRACKS as V1_VALIDATION
from amr_gym.bench.protocols import Block, FeasibilityRule, protocol_by_name
from amr_gym.classroom import secret


@pytest.fixture(scope="module")
def v3():
    return protocol_by_name("v3")


def _seed(track: str) -> int:
    return int(track.rsplit("-", 1)[1])


def _task_digest(protocol) -> str:
    data = [
        [t, b.env_id, b.env_kwargs, b.labels, b.episodes]
        for t, bs in protocol.blocks.items()
        for b in bs
    ]
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def test_reference_completes_the_nominal_tier(v3):
    """Tier (a)'s nominal robot on v1 (a fifth of its tasks) and the paper's track."""
    (a,) = v3.tier_blocks("a", scale=0.2)
    tasks = list(a.episodes) + list(v3.blocks["e"][0].episodes)
    rows = fz.run_reference(tasks, env_id=pv3.ENV_ID, env_kwargs=a.env_kwargs)
    assert [(r["track"], r["seed"]) for r in rows] == tasks
    assert all(r["completed"] and r["completion"] == 1.0 for r in rows), rows
    # On the line: the worst RMS lateral error is a few millimetres (the line is 5 cm).
    assert max(r["rms_lateral_m"] for r in rows) < 0.01


def test_reference_ignores_the_centroid_method_on_v1():
    """On v1 ground truth ends the episode, so the raster and fast centroids give the
    reference the same episode (why the screening drops ``centroid_method``)."""
    tasks = [("generated-4001", 1), ("hairpin-4003", 1)]
    kwargs = {**pv3._base(), "conditions": "randomized"}
    fast = fz.run_reference(tasks, env_id=pv3.ENV_ID, env_kwargs=kwargs)
    raster = fz.run_reference(
        tasks, env_id=pv3.ENV_ID, env_kwargs={**kwargs, "centroid_method": "raster"}
    )
    assert fast == raster


def test_task_list_is_deterministic_in_a_fresh_process(v3):
    again = pv3.protocol_v3()
    assert _task_digest(again) == _task_digest(v3)
    code = (
        "from amr_gym.bench.protocols import protocol_by_name; "
        "import tests.test_protocol_v3 as t; print(t._task_digest(protocol_by_name('v3')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert out.stdout.strip() == _task_digest(v3)


def test_tier_c_holds_at_least_60_distinct_worlds(v3):
    (c,) = v3.blocks["c"]
    assert len(c.episodes) >= 60 and c.env_id == "AMRTrack-v1"
    kwargs = {k: v for k, v in c.env_kwargs.items() if k != "centroid_method"}
    worlds = fz.task_worlds(c.episodes, env_id=c.env_id, env_kwargs=kwargs)
    assert len(set(worlds)) >= 60
    # Distinct robots too, not only distinct frame seeds: the robots of 20 tasks.
    import gymnasium as gym

    robots = set()
    for track, seed in c.episodes[::5]:
        env = gym.make(c.env_id, track=track, **kwargs)
        _, info = env.reset(seed=seed)
        robots.add(json.dumps(info["conditions"]["robot"], sort_keys=True))
        env.close()
    assert len(robots) == len(c.episodes[::5])


def test_splits_are_disjoint_from_training_validation_v2_and_hidden(v3):
    tested = set(v3.tested_tracks())
    calibration = set(pv2.CALIBRATION_TRACKS)
    seeded = tested - calibration
    assert not seeded & set(pv2.V2_TRAIN_TRACKS)
    assert not seeded & set(pv2.V2_VALIDATION_TRACKS)
    assert not seeded & set(pv2.tested_tracks())
    assert not seeded & (set(V1_TRAIN) | set(V1_VALIDATION) | set(V1_TEST))
    assert min(_seed(t) for t in seeded) >= pv3.V3_TEST_SEED_BASE
    assert max(_seed(t) for t in seeded) < secret.HIDDEN_SEED_BASE
    hidden = secret.hidden_tracks(secret.Secret(b"a test secret, not a real one"), "v2", 200)
    assert not set(hidden) & tested
    # Tier (e) is the calibration track only; (a)-(d) never test on it.
    assert set(v3.tested_tracks(("e",))) == calibration
    assert not set(v3.tested_tracks(("a", "b", "c", "d"))) & calibration
    # The spare reset seeds of the replacement rule are not drawn by any block.
    rule = v3.feasibility
    spare = range(rule.spare_seed_base, rule.spare_seed_base + rule.tries)
    assert not {s for bs in v3.blocks.values() for b in bs for _, s in b.episodes} & set(spare)


def test_latency_is_labelled_in_total_frames_and_curves_start_nominal(v3):
    from amr_gym.plants.base import RobotParameters

    nominal = RobotParameters()
    for b in v3.blocks["d"]:
        name, size = b.labels["shift"], b.labels["shift_size"]
        robot = b.env_kwargs.get("robot")
        if name == "latency":
            assert robot["latency_frames"] == size
        if size == v3.shifts[name].sizes[0] and robot is not None:
            assert robot == {**robot, **vars(nominal)}, (name, size)
    assert v3.shifts["latency"].sizes[0] == nominal.latency_frames == 2


@pytest.fixture(scope="module")
def weak_screening():
    """A randomised block screened with a deliberately weak reference, so that some tasks
    are infeasible and the rule has something to replace."""
    block = Block(
        "c",
        tuple((f"hairpin-{4000 + i}", 1) for i in range(6)),
        {**pv3._base(), "conditions": "randomized"},
        {"conditions": "randomized"},
        pv3.ENV_ID,
    )
    rule = FeasibilityRule(spare_seed_base=100_000, tries=4)
    gains = fz.ReferenceGains(k=1.0, lookahead_m=0.05, lag_comp=0.0)
    return block, rule, gains, fz.screen(block, rule, gains=gains)


def test_replacement_rule_is_deterministic_and_counted(weak_screening):
    block, rule, gains, sc = weak_screening
    bad = [(r["track"], r["seed"]) for r in sc.drawn if not r["completed"]]
    assert bad, "the weak reference should fail somewhere"
    assert [task for task, _ in sc.replacements] == bad
    again = fz.screen(block, rule, gains=gains)
    assert again.replacements == sc.replacements and again.block == sc.block
    # Each replacement is the first spare seed of its track that the reference completes.
    for task, new in sc.replacements:
        spares = [(task[0], rule.spare_seed_base + j) for j in range(rule.tries)]
        rows = fz.run_reference(
            spares, env_id=block.env_id, env_kwargs=block.env_kwargs, gains=gains
        )
        first = next(((r["track"], r["seed"]) for r in rows if r["completed"]), None)
        assert new == first
    kept = [t for t in block.episodes if t not in bad]
    assert set(kept) <= set(sc.block.episodes)
    assert len(sc.block.episodes) == len(block.episodes) - sum(
        n is None for _, n in sc.replacements
    )
    assert sc.feasible_fraction == pytest.approx(1 - len(bad) / len(block.episodes))


def _small(v3):
    """v3 with a few tasks per tier (a protocol is data: replace its blocks)."""
    d = [b for b in v3.blocks["d"] if b.labels["shift"] in ("latency", "speed")]
    d = [replace(b, episodes=b.episodes[:2]) for b in d if b.labels["shift_size"] in (2, 6, 1.0)]
    blocks = {
        "a": (replace(v3.blocks["a"][0], episodes=v3.blocks["a"][0].episodes[::40]),),
        "c": (replace(v3.blocks["c"][0], episodes=v3.blocks["c"][0].episodes[::40]),),
        "d": tuple(d),
    }
    return replace(v3, blocks=blocks, tiers={t: v3.tiers[t] for t in blocks})


def test_reduced_v3_run_writes_the_result_set(v3, tmp_path):
    from amr_gym.bench import runner

    small = _small(v3)
    result = runner.run(small, ["P", "PID"], out_dir=tmp_path, progress=False, reps=50)
    assert not result.failures
    out = tmp_path / "leaderboard_v3"
    readme = (out / "README.md").read_text(encoding="utf-8").splitlines()
    assert readme[0] == "# AMRTrack-v1 leaderboard, protocol v3"
    assert readme[2].startswith("**No learned-vs-classical verdict**")  # P, PID: no learned
    assert any(line.startswith("- Tier (a): **") for line in readme[:8])
    for name in ("episodes.csv", "feasibility.csv", "tier_a.md", "tier_c.csv", "MANIFEST.json"):
        assert (out / name).exists(), name
    assert list(out.glob("*.png"))
    with (out / "episodes.csv").open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    n_tasks = sum(len(b.episodes) for bs in small.blocks.values() for b in bs)
    assert len(rows) == 2 * n_tasks
    assert {r["env_id"] for r in rows} == {"AMRTrack-v1"} and all(r["world"] for r in rows)
    # Tier (c): each task its own world; the README counts them.
    c_worlds = {r["world"] for r in rows if r["tier"] == "c"}
    assert len(c_worlds) == len(small.blocks["c"][0].episodes)
    assert f"Tier (c): {len(c_worlds)} distinct worlds" in "\n".join(readme)
    with (out / "feasibility.csv").open(encoding="utf-8") as f:
        feas = list(csv.DictReader(f))
    assert len(feas) == n_tasks
    assert np.isfinite([float(r["rms_lateral_m"]) for r in feas]).all()


def test_bad_tier_and_scale_fail_clearly(v3):
    with pytest.raises(ValueError, match="unknown tier 'z' of protocol v3: expected some of a"):
        v3.check_tiers("a,z")
    with pytest.raises(ValueError, match=r"scale must be in \(0, 1\], got 2"):
        v3.tier_blocks("a", scale=2)
    with pytest.raises(
        ValueError, match="unknown protocol 'v9': expected one of default, tiny, v2, v3"
    ):
        protocol_by_name("v9")
    with pytest.raises(ValueError, match="repeats a"):
        Block("a", (("sbend-4000", 0), ("sbend-4000", 0)))


def test_poi_tasks_needed_bounds_the_half_width():
    n = pv3.poi_tasks_needed()
    assert 1.96 * 0.5 / np.sqrt(n) <= 0.1 < 1.96 * 0.5 / np.sqrt(n - 1)
    with pytest.raises(ValueError, match="must be > 0"):
        pv3.poi_tasks_needed(0.0)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--protocol", "v3", "--tiers", "a,z"], "unknown tier 'z' of protocol v3"),
        (["--protocol", "v3", "--scale", "1.5"], "--scale must be in (0, 1], got 1.5"),
        (["--protocol", "v2", "--scale", "0.5"], "--scale needs --protocol v3"),
        (["--scale", "0.5"], "--scale needs --protocol v3"),
        (["--protocol", "v3", "--ray", "--workers", "2"], "--ray and --workers 2: choose one"),
        (["--protocol", "v3", "--plant", "identified"], "runs on the kinematic plant"),
    ],
)
def test_leaderboard_v3_rejects_bad_options(argv, message, capsys, tmp_path):
    from amr_gym.cli import main

    with pytest.raises(SystemExit) as info:
        main(["leaderboard", "--out", str(tmp_path), "--no-progress", *argv])
    assert info.value.code == 2
    assert message in " ".join(capsys.readouterr().err.split())
    assert not (tmp_path / "leaderboard_v3").exists()


def test_run_entry_runs_a_block_on_its_env_batched_and_scalar_alike(v3):
    from amr_gym.baselines.loader import load_entry
    from amr_gym.bench.leaderboard import run_entry

    block = replace(v3.blocks["a"][0], episodes=v3.blocks["a"][0].episodes[::30])
    pid = load_entry("PID")
    batched = run_entry(pid, block.protocol())
    scalar = run_entry(pid, block.protocol(), batched=False)
    assert [(r["track"], r["seed"]) for r in batched] == list(block.episodes)
    assert {r["env_id"] for r in batched} == {"AMRTrack-v1"}
    assert batched == scalar


def test_an_explicit_task_list_must_use_the_protocols_tracks_and_seeds():
    from amr_gym.bench.protocol import Protocol

    with pytest.raises(ValueError, match=r"task \('sbend-4001', 3\) is not among"):
        Protocol(tracks=("sbend-4001",), seeds=(0,), pairs=(("sbend-4001", 3),))


@pytest.mark.slow
def test_reference_completes_975_percent_of_a_randomised_c_style_sample():
    """40 distinct (track, seed) worlds on validation tracks, randomised conditions: the
    figure issue 20 asks of the reference (the raster centroid does not change it on v1,
    see above, so it runs batched)."""
    tasks = [(f"{f}-{s}", 1) for f in pv2.V2_TRAIN_FAMILIES for s in range(2000, 2008)]
    kwargs = {**pv3._base(), "conditions": "randomized"}
    rows = fz.run_reference(tasks, env_id=pv3.ENV_ID, env_kwargs=kwargs)
    assert len({r["world"] for r in rows}) == 40
    assert sum(r["completed"] for r in rows) / len(rows) >= 0.975
