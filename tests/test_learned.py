"""The learned entries of protocol v2 (issue 14, item 5): PPO-DR, PPO-CNN, RPPO."""

from __future__ import annotations

import base64
import json
import pickle
import zipfile

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from amr_gym.baselines import learned  # noqa: E402
from amr_gym.baselines.learned import (  # noqa: E402
    IMAGE_SHAPE,
    SHIPPED,
    CNNPolicy,
    ImageFeatureConfig,
    ImageFeatures,
    RecurrentPolicy,
)
from amr_gym.baselines.loader import EntryError, builtin_entries, load_entry  # noqa: E402
from amr_gym.baselines.ppo import PPOPolicy, load_model  # noqa: E402
from amr_gym.baselines.sb3_zip import UnsafeModelError, load_safe  # noqa: E402


class Payload:
    """Unpickling this writes the marker file (what an attacker's zip would do)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (eval, (f"open({self.marker!r}, 'w').write('pwned') and 64",))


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


def _images(n: int, seed: int = 0) -> list[np.ndarray]:
    """Camera images of a dark line on a bright floor at random columns, with noise."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        image = np.full(IMAGE_SHAPE, 200, dtype=np.uint8)
        col = int(rng.integers(5, 75))
        image[:, col - 3 : col + 3] = 30
        noise = rng.integers(-10, 10, size=IMAGE_SHAPE)
        out.append(np.clip(image.astype(int) + noise, 0, 255).astype(np.uint8))
    return out


def _centroids(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [np.array([c], dtype=np.float32) for c in rng.uniform(40.0, 280.0, n)]


@pytest.mark.parametrize(
    ("name", "kind", "cls"),
    [("PPO-DR", "mlp", PPOPolicy), ("PPO-CNN", "cnn", CNNPolicy), ("RPPO", "recurrent", None)],
)
def test_each_shipped_entry_loads_safely_acts_and_is_deterministic(name, kind, cls):
    path = SHIPPED[name]
    assert path.stat().st_size < 3_000_000  # small enough to ship
    assert load_safe(path).kind == kind
    entry = load_entry(name)
    assert entry.name == name and entry.source == "built-in"
    assert isinstance(entry.controller, cls or RecurrentPolicy)
    training = entry.controller.training
    assert training["plant"] == "kinematic" and training["seed"] == 0
    obs = _images(60) if kind == "cnn" else _centroids(60)
    runs = []
    for _ in range(2):  # a fresh load of the same zip: the same actions
        controller = load_entry(name).controller
        controller.reset()
        actions = np.array([controller.act(o) for o in obs])
        assert actions.shape == (60, 1) and actions.dtype == np.float32
        assert np.all(np.abs(actions) <= 1.0)  # the action limit is 1 V
        runs.append(actions)
    assert np.array_equal(runs[0], runs[1])
    assert np.unique(np.sign(runs[0])).size >= 2  # the inputs exercise both directions


def test_the_cnn_entry_asks_for_images_and_refuses_a_centroid():
    controller = load_entry("PPO-CNN").controller
    assert controller.obs_mode == "image"
    controller.reset()
    with pytest.raises(ValueError, match=r"uint8 camera image of shape \(60, 80, 1\)"):
        controller.act(np.array([160.0], dtype=np.float32))


def test_recurrent_state_carries_over_steps_and_reset_clears_it():
    controller = load_entry("RPPO").controller
    obs = _centroids(30, seed=1)
    controller.reset()
    assert controller.state is None
    first = [controller.act(o) for o in obs]
    assert controller.state is not None
    # the LSTM remembers: the same observation held for a while gives changing actions
    held = [controller.act(obs[0])[0] for _ in range(10)]
    assert len(set(held)) > 1
    controller.reset()
    assert controller.state is None
    assert np.array_equal(np.array(first), np.array([controller.act(o) for o in obs]))


def test_image_features_stack_newest_first_and_fill_at_the_first_frame():
    features = ImageFeatures(ImageFeatureConfig(frames=3))
    a, b = (np.full(IMAGE_SHAPE, v, dtype=np.uint8) for v in (10, 20))
    first = features.observe(a)
    assert first.shape == (60, 80, 3) and np.all(first == 10)
    second = features.observe(b)
    assert list(second[0, 0]) == [20, 10, 10]
    assert list(features.observe(a)[0, 0]) == [10, 20, 10]
    features.reset()
    assert np.all(features.observe(b) == 20)
    assert features.record(2.0) == 1.0  # clipped to [-1, 1], times the 1 V limit
    with pytest.raises(ValueError, match="frames must be an integer >= 1"):
        ImageFeatureConfig(frames=0)
    with pytest.raises(ValueError, match="unknown image feature settings: fps"):
        ImageFeatureConfig.from_dict({"fps": 3})


@pytest.mark.parametrize("name", ["PPO-CNN", "RPPO"])
def test_a_pickle_in_the_weights_is_refused(tmp_path, name):
    marker = tmp_path / "marker"
    evil = _rewrite(
        SHIPPED[name],
        tmp_path / "evil.zip",
        files={"policy.pth": pickle.dumps(Payload(marker), protocol=2)},
    )
    with pytest.raises(UnsafeModelError, match="more than tensors.*--unsafe-load"):
        load_model(evil)
    with pytest.raises(EntryError, match="'evil'.*--unsafe-load"):
        load_entry(str(evil))
    assert not marker.exists()


@pytest.mark.parametrize("name", ["PPO-CNN", "RPPO"])
def test_a_pickled_payload_in_data_never_runs_and_the_zip_acts_as_shipped(tmp_path, name):
    marker = tmp_path / "marker"
    blob = base64.b64encode(pickle.dumps(Payload(marker))).decode()

    def edit(data):
        data["learning_rate"] = {":type:": "<class 'function'>", ":serialized:": blob}
        return data

    evil = _rewrite(SHIPPED[name], tmp_path / "evil.zip", data=edit)
    entry, shipped = load_entry(f"mine={evil}"), load_entry(name)
    obs = _images(20) if name == "PPO-CNN" else _centroids(20)
    entry.controller.reset(), shipped.controller.reset()
    for o in obs:
        assert np.array_equal(entry.controller.act(o), shipped.controller.act(o))
    assert not marker.exists()


def test_the_cnn_zip_may_name_only_the_small_cnn(tmp_path):
    def other(data):
        data["policy_kwargs"]["features_extractor_class"] = "<class 'evil.module.Net'>"
        return data

    zip_path = _rewrite(SHIPPED["PPO-CNN"], tmp_path / "other.zip", data=other)
    with pytest.raises(UnsafeModelError, match="evil.module.Net.*is not one the safe loader knows"):
        load_model(zip_path)

    def activation(data):  # a pickled activation function beside the extractor
        data["policy_kwargs"]["activation_fn"] = "<class 'torch.nn.modules.activation.ReLU'>"
        return data

    zip_path = _rewrite(SHIPPED["PPO-CNN"], tmp_path / "act.zip", data=activation)
    with pytest.raises(UnsafeModelError, match=r"\['activation_fn'\] are not understood"):
        load_model(zip_path)

    def not_an_image(data):
        data["observation_space"]["high"] = data["observation_space"]["high"].replace("255", "7")
        return data

    zip_path = _rewrite(SHIPPED["PPO-CNN"], tmp_path / "box.zip", data=not_an_image)
    with pytest.raises(UnsafeModelError, match="high = 255 everywhere"):
        load_model(zip_path)


def test_the_recurrent_zip_refuses_non_plain_kwargs_and_wrong_sizes(tmp_path):
    def pickled(data):
        data["policy_kwargs"] = {
            ":type:": "<class 'dict'>",
            ":serialized:": "gAR9lC4=",
            "lstm_hidden_size": 32,
        }
        return data

    zip_path = _rewrite(SHIPPED["RPPO"], tmp_path / "pickled.zip", data=pickled)
    with pytest.raises(UnsafeModelError, match="policy_kwargs hold Python objects"):
        load_model(zip_path)

    def as_text(data):
        data["policy_kwargs"]["lstm_hidden_size"] = "32"
        return data

    zip_path = _rewrite(SHIPPED["RPPO"], tmp_path / "text.zip", data=as_text)
    with pytest.raises(UnsafeModelError, match="lstm_hidden_size = '32' is not plain"):
        load_model(zip_path)

    def bigger(data):
        data["policy_kwargs"]["lstm_hidden_size"] = 48
        return data

    zip_path = _rewrite(SHIPPED["RPPO"], tmp_path / "bigger.zip", data=bigger)
    with pytest.raises(UnsafeModelError, match="do not fit a recurrent PPO policy"):
        load_model(zip_path)


def test_the_loader_lists_the_learned_entries_and_dispatches_zips():
    assert {"PPO-DR", "PPO-CNN", "RPPO"} <= set(builtin_entries())
    assert isinstance(load_entry(f"x={SHIPPED['PPO-CNN']}").controller, CNNPolicy)
    assert isinstance(load_entry(f"y={SHIPPED['RPPO']}").controller, RecurrentPolicy)
    assert isinstance(load_entry(f"z={SHIPPED['PPO-DR']}").controller, PPOPolicy)


def test_a_missing_weights_file_is_named(tmp_path, monkeypatch):
    monkeypatch.setitem(learned.SHIPPED, "RPPO", tmp_path / "none.zip")
    with pytest.raises(EntryError, match="'RPPO'.*no shipped weights for RPPO"):
        load_entry("RPPO")
