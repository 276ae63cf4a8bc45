"""What the grader writes: the score table, a student's Markdown report and figure, the
class's CSV.

The figure shows the centroid and dV against time, the student's beside the lead's, on
every hidden episode (not the robot's path: a picture of a hidden track would let a
student fit it). For ``reidentify_noise`` it is the Bode plot of the student's model
against the hidden robot's truth.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from amr_gym import paper
from amr_gym.bench.scoring import to_csv, write_atomic

#: Columns of the class's CSV.
CSV_COLUMNS: tuple[str, ...] = (
    "student",
    "assignment",
    "mode",
    "sandboxed",
    "verdict",
    "error",
    "student_rms_error_px",
    "lead_rms_error_px",
    "effort_ratio",
    "smoothness_ratio",
    "median_response_ms",
    "model_db",
    "model_deg",
    "reason",
)


def score_table(verdict) -> str:
    """The scores as a small Markdown table (empty if there are none)."""
    s = {k: v for k, v in verdict.scores.items() if isinstance(v, (int, float))}
    if not s:
        return ""
    lines = ["| score | value |", "|---|---|"]
    lines += [f"| {k} | {_fmt(v)} |" for k, v in s.items()]
    return "\n".join(lines)


def _fmt(value) -> str:
    if isinstance(value, float):
        return "n/a" if math.isnan(value) else f"{value:.4g}"
    return str(value)


def csv_row(student: str, verdict) -> dict:
    """One row of the class's CSV."""
    row = {
        "student": student,
        "assignment": verdict.assignment,
        "mode": verdict.mode,
        "sandboxed": int(verdict.sandboxed),
        "verdict": verdict.word,
        "error": int(verdict.error),
        "reason": verdict.reason,
    }
    row.update({k: v for k, v in verdict.scores.items() if k in CSV_COLUMNS})
    return row


def write_csv(path: str | Path, rows: list[dict]) -> Path:
    """The class's CSV, written atomically."""
    return write_atomic(path, to_csv(rows, CSV_COLUMNS))


def figure(verdict, path: str | Path) -> Path | None:
    """The trajectory (or Bode) figure of ``verdict`` as a PNG; None if nothing to draw."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    traces = verdict.traces
    if "model" in traces:
        fig = _bode(plt, traces["model"], traces["truth"])
    elif traces.get("lead"):
        fig = _trajectories(plt, traces["lead"], traces.get("student"))
    else:
        return None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(path)
    return path


def _trajectories(plt, lead, student):
    n = len(lead)
    fig, axes = plt.subplots(2, n, figsize=(3.2 * n, 4.8), squeeze=False, sharey="row")
    for i, ref in enumerate(lead):
        top, bottom = axes[0, i], axes[1, i]
        runs = [("lead", ref, "tab:gray")]
        if student is not None and i < len(student):
            runs.append(("student", student[i], "tab:blue"))
        for label, ep, colour in runs:
            t = np.arange(ep.centroid_px.size) * paper.TS
            top.plot(t, ep.centroid_px, color=colour, lw=0.8, label=label)
            bottom.plot(t[1:], ep.dv, color=colour, lw=0.8, label=label)
        top.axhline(paper.REFERENCE_PX, color="k", lw=0.5)
        top.set_title(ref.row["track"], fontsize=9)
        bottom.set_xlabel("time (s)")
    axes[0, 0].set_ylabel("centroid (px)")
    axes[1, 0].set_ylabel("dV (V)")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def _bode(plt, model, truth):
    w = np.logspace(-1, 1.3, 200)
    fig, (mag, ph) = plt.subplots(2, 1, figsize=(5.5, 5), sharex=True)
    for label, g, style in (("true robot", truth, "k-"), ("your model", model, "b--")):
        resp = np.asarray(g(1j * w)).reshape(-1)
        mag.semilogx(w, 20 * np.log10(np.abs(resp)), style, label=label)
        ph.semilogx(w, np.degrees(np.unwrap(np.angle(resp))), style)
    for ax in (mag, ph):
        ax.axvspan(1.0, 8.0, color="0.92")
    mag.set_ylabel("|G_ol| (dB)")
    ph.set_ylabel("phase (deg)")
    ph.set_xlabel("frequency (rad/s); shaded: the graded band")
    mag.legend()
    fig.tight_layout()
    return fig


def markdown(student: str, verdict, figure_name: str | None) -> str:
    """A student's report."""
    how = "" if verdict.sandboxed else ", unsandboxed"
    lines = [
        f"# {student}: {verdict.assignment}",
        "",
        f"**Verdict: {verdict.word}** ({verdict.mode}{how})",
        "",
    ]
    if verdict.mode == "practice":
        lines += ["Practice mode: public tracks and robot, not a grade.", ""]
    if not verdict.sandboxed:
        lines += [
            "**Unsandboxed**: the student's code ran without the OS sandbox "
            "(--allow-unsandboxed), as the grading user.",
            "",
        ]
    if verdict.reasons:
        lines += ["Reasons:", ""] + [f"- {r}" for r in verdict.reasons] + [""]
    else:
        lines += [verdict.reason, ""]
    table = score_table(verdict)
    if table:
        lines += ["## Scores", "", table, ""]
    if figure_name:
        lines += ["## Figure", "", f"![trajectories]({figure_name})", ""]
    return "\n".join(lines)


def write_student_report(out_dir: str | Path, student: str, verdict) -> Path:
    """``<out_dir>/<student>.md`` and ``<student>.png``; returns the Markdown's path."""
    out_dir = Path(out_dir)
    png = figure(verdict, out_dir / f"{student}.png")
    text = markdown(student, verdict, png.name if png else None)
    return write_atomic(out_dir / f"{student}.md", text)
