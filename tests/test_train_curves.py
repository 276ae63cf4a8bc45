"""``python -m amr_gym.train.dr_report curves``: the validation curves of groups of runs
(the recurrent diagnosis' figure), ``oscillation`` (how a loop rings), and their errors
on bad arguments.
"""

from __future__ import annotations

import pytest

pytest.importorskip("matplotlib")

from amr_gym.train import dr_report  # noqa: E402

HEADER = "timesteps,wall_s,completed,rms_error_px,lap_equivalent_px\n"


def _run(path, rows):
    path.mkdir()
    text = HEADER + "".join(f"{t},1,1,{e},{e}\n" for t, e in rows)
    (path / "eval.csv").write_text(text, encoding="utf-8")
    return path


def test_curves_writes_one_png_of_every_group(tmp_path):
    a = _run(tmp_path / "a", [(25000, 120.0), (50000, 90.0)])
    b = _run(tmp_path / "b", [(25000, 60.0), (50000, 30.0)])
    out = tmp_path / "curves.png"
    argv = ["curves", "--group", f"lstm={a}", "--group", f"mlp={b}", "--out", str(out)]
    assert dr_report.main([*argv, "--reference", "LQG-delay=15.5"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "extra, message",
    [(["--group", "nolabel"], "label=dir"), (["--group", "x=a", "--reference", "PID"], "NAME=PX")],
)
def test_curves_rejects_bad_groups_and_references(tmp_path, capsys, extra, message):
    with pytest.raises(SystemExit):
        dr_report.main(["curves", *extra, "--out", str(tmp_path / "c.png")])
    assert message in capsys.readouterr().err
    assert not (tmp_path / "c.png").exists()


def test_oscillation_table_is_the_scalar_loops_episode(tmp_path):
    """PID on one validation track under one world: the table's RMS error is the scalar
    loop's, its sign changes per second and RMS dV are computed again from that episode
    here; the figure is a PNG and the table sits beside it."""
    import gymnasium as gym
    import numpy as np

    from amr_gym.baselines.pid import PIDController
    from amr_gym.bench.evaluation import run_episode
    from amr_gym.train import dr

    out = tmp_path / "osc.png"
    track = dr.validation_tracks(10)[0]
    table = dr_report.oscillation({"PID": "PID"}, ["speed x1.3"], out)
    env = gym.make(
        "AMRTrack-v1",
        track=track,
        **{**dr.VALIDATION_BASE, "conditions": dr.VALIDATION_WORLDS["speed x1.3"]},
    )
    ep = run_episode(PIDController(), env, 0, name="PID")
    env.close()
    err = ep.centroid_px[1:] - 160.0
    changes = np.count_nonzero(np.diff(np.sign(err)) != 0) / (len(err) * 0.05)
    rms_dv = np.sqrt(np.mean(np.asarray(ep.dv) ** 2))
    row = f"| PID | speed x1.3 | {ep.row['rms_error_px']:.1f} | {changes:.2f} | {rms_dv:.3f} |"
    assert row in table
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.with_suffix(".md").read_text(encoding="utf-8") == table


def test_oscillation_rejects_unknown_worlds_and_bad_entries(tmp_path, capsys):
    with pytest.raises(ValueError, match="unknown or no validation world.*'windy'.*known: "):
        dr_report.oscillation({"PID": "PID"}, ["windy"], tmp_path / "o.png")
    with pytest.raises(SystemExit):
        dr_report.main(["oscillation", "--entry", "PID", "--world", "nominal", "--out", "o.png"])
    assert "an entry is LABEL=SPEC, got 'PID'" in capsys.readouterr().err
    assert not (tmp_path / "o.png").exists()
