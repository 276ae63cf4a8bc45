"""``amr-gym paper-check``: the paper's results on the simulator, as a report with figures."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from amr_gym import paper
from amr_gym.cli import _options
from amr_gym.utils.atomic import result_set
from amr_gym.workflow.design import settling_time
from amr_gym.workflow.experiments import (
    STEADY_WINDOW_S,
    STEP_PX,
    competition_lap,
    p_loop_poles,
    reference_step,
)

NAME = "paper-check"
HELP = (
    "Reproduce the paper's results (P settling time, P vs lead on the competition "
    "track, the reference step of Fig. 12) and write results/paper_checks/ (report and PNGs)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``amr-gym paper-check``."""
    _options.add_plant(parser, "identified", "plant model (default: identified)")
    _options.add_out(parser, "results", "parent of the result set paper_checks/ (default: results)")


def run(args: argparse.Namespace) -> int:
    """Run the checks, print and write the report."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from amr_gym.baselines import LeadCompensator, PController

    out: Path = args.out
    suffix = "" if args.plant == "identified" else f"_{args.plant}"
    poles = p_loop_poles()
    ts_poles = settling_time(poles)
    controllers = {"P": PController(), "lead": LeadCompensator()}

    laps = {n: competition_lap(c, plant=args.plant, name=n) for n, c in controllers.items()}
    steps = {n: reference_step(c, plant=args.plant, name=n) for n, c in controllers.items()}

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.6), dpi=100)
    for n, ep in laps.items():
        t = np.arange(ep.centroid_px.size) * paper.TS
        ax1.plot(t, ep.centroid_px, label=f"{n} ({ep.row['end']})", lw=1)
        ax2.plot(ep.xy[:, 0], ep.xy[:, 1], label=n, lw=1)
    ax1.axhline(paper.REFERENCE_PX, color="k", lw=0.5)
    for edge in (0, paper.IMAGE_WIDTH_PX):
        ax1.axhline(edge, color="r", lw=0.5, ls="--")
    ax1.set(xlabel="time [s]", ylabel="centroid [px]", title="competition track (cf. Fig. 11)")
    ax1.legend()
    ax2.set(xlabel="x [m]", ylabel="y [m]", title="path", aspect="equal")
    ax2.legend()
    fig.tight_layout()
    figures = {f"paper_competition{suffix}.png": fig}

    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=100)
    for n, (t, y, _, _) in steps.items():
        ax.plot(t, y, label=n, lw=1)
    ax.plot(t, steps["lead"][2], "k--", lw=0.8, label="reference")
    ax.set(
        xlabel="time [s]",
        ylabel="centroid [px]",
        xlim=(0, 25),
        title=f"reference step of {STEP_PX:g} px on the straight track (cf. Fig. 12)",
    )
    ax.legend()
    fig.tight_layout()
    figures[f"paper_step{suffix}.png"] = fig

    lines = [
        f"# The paper's results on the `{args.plant}` plant",
        "",
        f"Regenerate with `amr-gym paper-check --plant {args.plant}`.",
        "",
        "## Sec. IV: settling time of the P loop",
        "",
        f"Closed-loop poles of K G_ol(s), K = {paper.K_P}: "
        + ", ".join(f"{p.real:.4f}{p.imag:+.4f}j" for p in poles)
        + f"; 5 % settling time -ln(0.05)/sigma = **{ts_poles:.1f} s** "
        f"(paper: about {paper.P_SETTLING_TIME_S:g} s).",
        "",
        "## Sec. V: one lap of the competition track",
        "",
        "| controller | end | completion | RMS error [px] | max error [px] | RMS dV [V] |",
        "|---|---|---|---|---|---|",
    ]
    for n, ep in laps.items():
        r = ep.row
        lines.append(
            f"| {n} | {r['end']} | {r['completion']:.3f} | {r['rms_error_px']:.1f} | "
            f"{r['max_error_px']:.1f} | {r['rms_dv']:.4f} |"
        )
    lines += [
        "",
        f"![competition](paper_competition{suffix}.png)",
        "",
        f"## Fig. 12: reference step of {STEP_PX:g} px on the straight track",
        "",
        "| controller | overshoot [%] | 5 % settling [s] | rise 10-90 % [s] | crossings of "
        f"the final value | RMS error {STEADY_WINDOW_S[0]:g}-{STEADY_WINDOW_S[1]:g} s after "
        "the step [px] | final change [px] |",
        "|---|---|---|---|---|---|---|",
    ]
    for n, (_, _, _, m) in steps.items():
        lines.append(
            f"| {n} | {m.overshoot_pct:.1f} | {m.settling_time_s:.2f} | "
            f"{m.rise_time_s:.2f} | {m.oscillations} | {m.steady_error_px:.2f} | "
            f"{m.final_value_px:.2f} |"
        )
    lines += [
        "",
        f"Both controllers have the same DC gain ({paper.K_P} V/px), so on a linear plant their "
        "true steady-state errors are equal; the difference Fig. 12 shows is the error at "
        "the end of a record of about 20 s, which P has not settled by.",
        "",
        f"![step](paper_step{suffix}.png)",
        "",
    ]
    text = "\n".join(lines)
    with result_set(out / f"paper_checks{suffix}") as rs:
        rs.write_text(f"paper_checks{suffix}.md", text)
        for name, figure in figures.items():
            rs.save_figure(name, figure)
    for figure in figures.values():
        plt.close(figure)
    print(text)
    print(f"wrote {rs.path}/")
    return 0
