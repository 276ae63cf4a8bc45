"""``python -m amr_gym.train.dr_report curves``: the validation curves of groups of runs
(the recurrent diagnosis' figure), and its errors on bad arguments.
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
