"""Model zips are data: nothing in them runs unless asked (issue 10, item 9 and the
``load_model`` threads item of 22)."""

from __future__ import annotations

import base64
import dataclasses
import json
import pickle
import zipfile

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402

from amr_gym.baselines.loader import EntryError, load_entry  # noqa: E402
from amr_gym.baselines.ppo import SHIPPED_MODEL, load_model  # noqa: E402
from amr_gym.baselines.sb3_zip import UnsafeModelError  # noqa: E402


class Payload:
    """Unpickling this writes the marker file (what an attacker's zip would do) and gives
    a learning rate, so that SB3's full load goes on.
    """

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (eval, (f"open({self.marker!r}, 'w').write('pwned') and 3e-4",))


def _rewrite(src, dst, *, data=None, files=None):
    """A copy of the zip ``src`` with ``data`` edited and members replaced."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            content = zin.read(item.filename)
            if item.filename == "data" and data is not None:
                content = json.dumps(data(json.loads(content))).encode()
            if files and item.filename in files:
                content = files[item.filename]
            zout.writestr(item, content)
    return dst


def _evil_data(marker):
    blob = base64.b64encode(pickle.dumps(Payload(marker))).decode()

    def edit(data):
        data["learning_rate"] = {":type:": "<class 'function'>", ":serialized:": blob}
        return data

    return edit


def test_the_shipped_model_loads_safely_and_acts_as_sb3s_loader():
    from stable_baselines3 import PPO

    safe = load_model(SHIPPED_MODEL)
    full = PPO.load(str(SHIPPED_MODEL), device="cpu")
    obs = np.random.default_rng(0).uniform(-1.5, 1.5, size=(400, 17)).astype(np.float32)
    a = np.array([safe.predict(o, deterministic=True)[0] for o in obs])
    b = np.array([full.predict(o, deterministic=True)[0] for o in obs])
    assert np.array_equal(a, b)
    assert np.unique(np.sign(a)).size == 2  # the observations exercise both directions
    assert safe.amr_features == full.amr_features and safe.amr_training == full.amr_training


def test_a_pickled_payload_in_data_never_runs_on_the_safe_path(tmp_path):
    marker = tmp_path / "marker"
    evil = _rewrite(SHIPPED_MODEL, tmp_path / "evil.zip", data=_evil_data(marker))
    model = load_model(evil)
    assert not marker.exists()
    assert model.observation_space.shape == (17,)
    # the payload is real: the explicit unsafe load runs it
    load_model(evil, unsafe=True)
    assert marker.read_text() == "pwned"


def test_a_pickle_in_the_weights_is_refused(tmp_path):
    marker = tmp_path / "marker"
    evil = _rewrite(
        SHIPPED_MODEL,
        tmp_path / "evil.zip",
        files={"policy.pth": pickle.dumps(Payload(marker), protocol=2)},
    )
    with pytest.raises(UnsafeModelError, match="more than tensors.*--unsafe-load"):
        load_model(evil)
    with pytest.raises(EntryError, match="'evil'.*--unsafe-load"):
        load_entry(str(evil))
    assert not marker.exists()


def test_a_custom_network_needs_the_unsafe_load(tmp_path):
    def edit(data):
        data["policy_kwargs"] = {":type:": "<class 'dict'>", ":serialized:": "gAR9lC4="}
        return data

    zip_path = _rewrite(SHIPPED_MODEL, tmp_path / "custom.zip", data=edit)
    with pytest.raises(UnsafeModelError, match="policy_kwargs hold Python objects"):
        load_model(zip_path)

    def wider(data):
        data["policy_kwargs"]["net_arch"] = {"pi": [32], "vf": [32]}
        return data

    with pytest.raises(UnsafeModelError, match="do not fit an MLP PPO policy"):
        load_model(_rewrite(SHIPPED_MODEL, tmp_path / "wider.zip", data=wider))
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(UnsafeModelError, match="not a readable zip"):
        load_model(tmp_path / "junk.zip")


def test_an_evil_zip_entry_acts_as_the_shipped_policy_without_running(tmp_path):
    from amr_gym.baselines.ppo import shipped_policy

    marker = tmp_path / "marker"
    evil = _rewrite(SHIPPED_MODEL, tmp_path / "evil.zip", data=_evil_data(marker))
    entry, shipped = load_entry(f"mine={evil}"), shipped_policy()
    assert entry.name == "mine"
    for centroid in np.linspace(40.0, 280.0, 50):
        obs = np.array([centroid], dtype=np.float32)
        assert np.array_equal(entry.controller.act(obs), shipped.act(obs))
    assert not marker.exists()


@pytest.mark.slow
def test_the_leaderboard_scores_an_evil_zip_without_running_it(tmp_path):
    from amr_gym.bench import leaderboard
    from amr_gym.bench.protocol import tiny_protocol

    marker = tmp_path / "marker"
    evil = _rewrite(SHIPPED_MODEL, tmp_path / "evil.zip", data=_evil_data(marker))
    one = dataclasses.replace(tiny_protocol(), tracks=tiny_protocol().tracks[1:])
    result = leaderboard.run(["PPO", str(evil)], one, None, progress=False)
    assert not marker.exists() and not result.failures
    ppo, zipped = result.rows
    assert zipped["policy"] == "evil" and zipped["rms_error_px"] == ppo["rms_error_px"]


def test_load_model_keeps_the_callers_torch_threads():
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        load_model(SHIPPED_MODEL)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_unsafe_load_help_says_it_runs_code():
    from amr_gym.cli import build_parser

    parser = build_parser()
    for command in ("leaderboard", "evaluate"):
        sub = parser._subparsers._group_actions[0].choices[command]
        text = " ".join(sub.format_help().split())
        assert "--unsafe-load" in text and "EXECUTES CODE stored in the file" in text
