"""Recorded videos play everywhere (issue 10, item 19): rendered frames have even sides,
so the H.264 files that Gymnasium's ``RecordVideo`` and ``amr-gym record-video`` write are
yuv420p (with an odd side moviepy leaves the choice to libx264, which keeps yuv444p, a
format browsers, QuickTime and hardware decoders do not play).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import amr_gym  # noqa: F401  (registers the env)
from amr_gym.world.render import TopDownRenderer
from amr_gym.world.tracks import BUILTIN_TRACKS, make_track


@pytest.mark.parametrize("track", [*BUILTIN_TRACKS, "generated-2", "generated-7"])
@pytest.mark.parametrize("plant", ["kinematic", "identified"])
def test_rendered_frames_have_even_sides(track, plant):
    env = gym.make("AMRTrack-v0", plant=plant, track=track, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([0.1], np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] % 2 == 0 and frame.shape[1] % 2 == 0, frame.shape


@pytest.mark.parametrize("width", [801, 63, 64.0, True])
def test_renderer_rejects_widths_a_video_cannot_take(width):
    with pytest.raises(ValueError, match="width must be"):
        TopDownRenderer(make_track("oval"), width=width)


def _pixel_format(path) -> str:
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    frames = imageio_ffmpeg.read_frames(str(path))
    meta = next(frames)
    frames.close()
    return meta["pix_fmt"]


@pytest.mark.slow
def test_record_video_writes_yuv420p(tmp_path):
    pytest.importorskip("moviepy")
    from amr_gym.cli.record_video import record

    path, info = record("lead", "competition", out=tmp_path / "videos", max_steps=12)
    assert path.is_file() and path.stat().st_size > 0
    assert _pixel_format(path).startswith("yuv420p")


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["kinematic", "identified"])
def test_record_video_wrapper_writes_yuv420p(tmp_path, plant):
    pytest.importorskip("moviepy")
    env = gym.make("AMRTrack-v0", plant=plant, render_mode="rgb_array", max_episode_steps=8)
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), name_prefix=plant)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.array([0.0], np.float32))
        done = terminated or truncated
    env.close()
    (path,) = (tmp_path / "videos").glob("*.mp4")
    assert _pixel_format(path).startswith("yuv420p")
