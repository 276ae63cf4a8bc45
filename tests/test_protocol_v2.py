"""Protocol v2: the splits are disjoint, the tiers are deterministic and valid, bad names
fail clearly, the result set is written all or nothing and v1 stays as it was."""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from amr_gym.bench import protocol_v2 as pv
from amr_gym.bench.protocol import TEST_TRACKS as V1_TEST
from amr_gym.bench.protocol import VALIDATION_TRACKS as V1_VALIDATION
from amr_gym.classroom import secret

REPO = Path(__file__).resolve().parents[1]


def _family(track: str) -> str:
    return track.rsplit("-", 1)[0]


def _seed(track: str) -> int:
    return int(track.rsplit("-", 1)[1])


def test_splits_are_disjoint():
    train, val = set(pv.V2_TRAIN_TRACKS), set(pv.V2_VALIDATION_TRACKS)
    test = set(pv.tested_tracks(("a", "b", "c", "d")))
    assert not train & val and not train & test and not val & test
    # (b) tests families no split trains or validates on; (a), (c), (d) only new seeds.
    assert not set(pv.V2_TRAIN_FAMILIES) & set(pv.V2_HELDOUT_FAMILIES)
    held = set(pv.tested_tracks(("b",)))
    assert {_family(t) for t in held} == set(pv.V2_HELDOUT_FAMILIES)
    assert {_family(t) for t in train | val} == set(pv.V2_TRAIN_FAMILIES)
    # The calibration targets test nothing in (a)-(d); tier (e) is competition only.
    calibration = set(pv.CALIBRATION_TRACKS) | set(pv.CALIBRATION_FAMILIES)
    assert not {_family(t) for t in test} & calibration and not test & calibration
    assert set(pv.tested_tracks(("e",))) == set(pv.CALIBRATION_TRACKS)
    # v1's validation and test tracks are not v2 training tracks.
    assert not train & (set(V1_VALIDATION) | set(V1_TEST))


def test_public_tracks_are_not_the_classrooms_hidden_ones():
    public = set(pv.V2_TRAIN_TRACKS) | set(pv.V2_VALIDATION_TRACKS) | set(pv.tested_tracks())
    seeded = [t for t in public if t not in pv.CALIBRATION_TRACKS]
    assert max(_seed(t) for t in seeded) < secret.HIDDEN_SEED_BASE
    hidden = secret.hidden_tracks(secret.Secret(b"a test secret, not a real one"), "v2", 200)
    assert not set(hidden) & public
    assert min(_seed(t) for t in hidden) >= secret.HIDDEN_SEED_BASE


def test_every_tier_track_builds():
    from amr_gym.world.tracks import make_track

    for track in pv.tested_tracks():
        assert make_track(track).lap_length > 1.0, track


def test_tier_sizes_match_the_docstring():
    sizes = {t: sum(len(b.episodes) for b in pv.tier_blocks(t)) for t in pv.TIERS}
    assert sizes == {"a": 60, "b": 60, "c": 60, "d": 280, "e": 5 + pv.PAPER_ENSEMBLE_MEMBERS}
    for t, n in sizes.items():
        assert f"| {t}    |" in pv.__doc__ and str(n if t != "e" else 5) in pv.__doc__


def test_shift_blocks_vary_one_thing_from_the_nominal_robot():
    from dataclasses import asdict

    from amr_gym.plants.base import RobotParameters

    nominal = asdict(RobotParameters())
    blocks = pv.tier_blocks("d")
    assert len(blocks) == sum(len(s[2]) for s in pv.SHIFTS.values())
    for b in blocks:
        robot = b.env_kwargs.get("robot", nominal)
        changed = {k for k in nominal if robot[k] != nominal[k]}
        if b.labels["shift_size"] == pv.SHIFTS[b.labels["shift"]][2][0]:
            assert not changed, b.labels  # the first size is the nominal robot
        assert len(changed) <= 1
        json.dumps(b.env_kwargs)  # plain data: isolated entries get the same worlds


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: pv.check_tiers("x"), r"unknown tier 'x': expected some of a, b, c, d, e"),
        (lambda: pv.check_tiers(["a", "f"]), r"unknown tier 'f'"),
        (lambda: pv.check_tiers([]), r"unknown tier"),
        (lambda: pv.tier_blocks("abc"), r"unknown tier 'abc'"),
        (lambda: pv.tier_blocks("a", scale=0.0), r"scale must be in \(0, 1\], got 0.0"),
    ],
)
def test_bad_tier_names_and_scales(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_check_tiers_reads_a_list_or_a_comma_string():
    assert pv.check_tiers("a,c") == ("a", "c")
    assert pv.check_tiers("d") == ("d",)


def test_cli_rejects_bad_tiers_and_tiers_without_v2():
    from amr_gym.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["leaderboard", "--protocol", "v2", "--tiers", "z", "--no-progress"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["leaderboard", "--tiers", "a", "--no-progress"])
    assert exc.value.code == 2


_ROWS_SCRIPT = """
from amr_gym.baselines.loader import load_entry
from amr_gym.bench.leaderboard import run_entry
from amr_gym.bench import protocol_v2 as pv
entry = load_entry("PID")
for tier in ("c", "d"):
    block = pv.tier_blocks(tier, scale=0.2)[-1]
    for r in run_entry(entry, block.protocol()):
        print(tier, r["track"], r["seed"], r["steps"], repr(r["rms_error_px"]), r["end"])
"""


def test_a_tiers_rows_are_the_same_in_any_process(outputs_across_processes):
    outputs = outputs_across_processes(_ROWS_SCRIPT)
    assert len(outputs) == 1 and len(next(iter(outputs)).splitlines()) == 5 + 5 * 2


def test_image_entries_get_image_observations(tmp_path):
    from amr_gym.bench import leaderboard_v2 as lb

    policy = tmp_path / "imagepolicy.py"
    policy.write_text(
        "import numpy as np\n"
        "class Policy:\n"
        "    obs_mode = 'image'\n"
        "    shapes = set()\n"
        "    def reset(self):\n"
        "        pass\n"
        "    def act(self, obs):\n"
        "        Policy.shapes.add(np.asarray(obs).ndim)\n"
        "        assert np.asarray(obs).ndim >= 2, 'not an image'\n"
        "        return np.zeros(1, dtype=np.float32)\n"
        "def make():\n"
        "    return Policy()\n"
    )
    result = lb.run([f"img={policy}:make"], ("a",), None, scale=0.01, progress=False, isolate=False)
    assert not result.failures, result.failures
    assert {r["obs_mode"] for r in result.rows} == {"image"}
    assert len(result.rows) == 2 * len(pv.V2_TRAIN_FAMILIES)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """A reduced v2 run of two classical entries, the feed-forward and PPO."""
    from amr_gym.bench import leaderboard_v2 as lb

    out = tmp_path_factory.mktemp("v2")
    result = lb.run(
        ["P", "PID", "feedforward", "PPO"], ("a", "b", "d", "e"), out, scale=0.01,
        progress=False, reps=50,
    )  # fmt: skip
    return out / lb.RESULT_SET, result


@pytest.mark.slow
def test_the_result_set_holds_every_file_and_field(small_run):
    from amr_gym.utils.atomic import verify

    path, result = small_run
    assert not result.failures
    verify(path)
    names = {p.name for p in path.iterdir()}
    for t in "abde":
        assert {f"tier_{t}.md", f"tier_{t}.csv", f"profiles_{t}.png"} <= names
        assert f"intervals_{t}_tracking.png" in names
    for family in ("classical", "learned", "diagnostic"):
        assert f"robustness_{family}.png" in names
    assert {"README.md", "episodes.csv", "gap.csv", "curves.csv", "improvement.png"} <= names
    with (path / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(result.rows)
    for key in ("env_id", "package_version", "protocol_version", "calibration_id", "tier"):
        assert all(r[key] for r in rows), key
    assert {r["protocol_version"] for r in rows} == {"2"}
    assert {r["tier"] for r in rows} == set("abde")
    readme = (path / "README.md").read_text()
    # no tier (c) in this run: the verdict says it cannot be given
    assert "## Verdict\n\nNo verdict: it needs a learned entry and tiers (c) and (d)." in readme
    assert "## Generalisation gap (a) - (b)" in readme


@pytest.mark.slow
def test_a_failed_write_leaves_the_last_result_set(small_run, monkeypatch):
    from matplotlib.figure import Figure

    from amr_gym.bench import leaderboard_v2 as lb
    from amr_gym.bench.report import figures as figs

    class Broken(Figure):
        """A figure whose save fails after the text files of the set are staged."""

        def savefig(self, *args, **kwargs):
            raise RuntimeError("cannot save")

    path, result = small_run
    before = {p.name: p.read_bytes() for p in path.iterdir()}
    monkeypatch.setattr(figs, "build", lambda *a, **k: {"x.png": Broken()})
    with pytest.raises(RuntimeError, match="cannot save"):
        lb.write(result, path.parent, reps=20)
    assert {p.name: p.read_bytes() for p in path.iterdir()} == before
    assert [p.name for p in path.parent.iterdir() if not p.name.startswith(".")] == [lb.RESULT_SET]


@pytest.mark.slow
def test_the_tier_statistics_resample_tracks_not_episodes(small_run):
    from amr_gym.bench.report.tiers import TierStats

    _, result = small_run
    rows = [r for r in result.rows if r["tier"] == "a"]
    ts = TierStats("a", rows, reps=50)
    # two seeds per track are one cell: the matrices are 1 run x 5 tracks
    assert all(m.shape == (1, len(pv.V2_TRAIN_FAMILIES)) for m in ts.sm.error_px.values())
    pid = [r for r in rows if r["policy"] == "PID"]
    cell = np.mean([float(r["rms_error_px"]) for r in pid if r["track"] == pid[0]["track"]])
    assert math.isclose(ts.sm.error_px["PID"][0, 0], cell, rel_tol=1e-9)


@pytest.mark.slow
def test_feedforward_fails_the_randomised_and_shifted_tiers():
    """The sanity floor: without feedback an entry loses the line under tiers (c) and
    (d) where the feedback entries keep it."""
    from amr_gym.bench import leaderboard_v2 as lb

    result = lb.run(["feedforward", "PID", "LQG"], ("c", "d"), None, scale=0.2, progress=False)
    assert not result.failures

    def completion(entry: str, tier: str, shifted_only: bool = False) -> float:
        rows = [r for r in result.rows if r["policy"] == entry and r["tier"] == tier]
        if shifted_only:
            rows = [r for r in rows if r["shift_size"] != pv.SHIFTS[r["shift"]][2][0]]
        return float(np.mean([r["completed"] for r in rows]))

    for tier, shifted in (("c", False), ("d", True)):
        feedback = min(completion("PID", tier, shifted), completion("LQG", tier, shifted))
        floor = completion("feedforward", tier, shifted)
        assert feedback - floor >= 0.25, (tier, floor, feedback)


def test_v1_cli_still_writes_only_the_v1_result_set(tmp_path):
    from amr_gym.cli import main

    code = main(["leaderboard", "--protocol", "tiny", "--out", str(tmp_path), "--no-progress"])
    assert code == 0
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == [
        "leaderboard"
    ]


def test_the_vectorised_improvement_probability_is_rliables():
    from rliable import metrics

    from amr_gym.bench.report.tiers import mann_whitney_poi, poi_stacked

    rng = np.random.default_rng(3)
    for runs in (1, 3):
        x = rng.integers(0, 4, size=(runs, 12)) / 4.0  # ties within and across entries
        y = rng.integers(0, 4, size=(runs, 12)) / 4.0
        y[:, 0] = x[:, 0]  # an identical task
        ours = mann_whitney_poi(np.stack([x, y], -1))[0]
        assert ours == pytest.approx(metrics.probability_of_improvement(x, y), abs=1e-12)
    # the bootstrap: the same point and interval as stats.improvement_probabilities
    from amr_gym.bench import stats

    x, y = rng.random((1, 9)), rng.random((1, 9))
    point, ci, _ = stats.improvement_probabilities({"x": x, "y": y}, [("x", "y")], reps=200)
    p, interval = poi_stacked(x, y, 200)
    assert p == pytest.approx(point["x,y"]) and np.allclose(interval, ci["x,y"])


@pytest.mark.slow
def test_rewrite_from_episodes_gives_the_same_tables(small_run):
    from amr_gym.bench import leaderboard_v2 as lb

    path, _ = small_run
    before = (path / "tier_a.md").read_text(), (path / "tier_d.md").read_text()
    lb.rewrite(path, reps=50)
    assert ((path / "tier_a.md").read_text(), (path / "tier_d.md").read_text()) == before
