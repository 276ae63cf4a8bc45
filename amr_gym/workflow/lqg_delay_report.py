"""``results/lqg_delay.md``: PID, LQG and LQG-delay on the v2 validation tracks across the
shifts of issue 22 (total latency, motor lag, speed, lag x2 with latency 4), batched.

Validation tracks only (``V2_VALIDATION_TRACKS``, where LQG-delay's design was selected
among the training-track candidates); no test track, test seed or calibration track.
The LQG column runs the LQG's design (2-frame predictor, :class:`LQGWeights` defaults)
through LQG-delay's batchable kernel, which equals :class:`LQGController` to rounding
(``tests/test_lqg_delay.py``). Run: ``python -m amr_gym.workflow.lqg_delay_report``.
"""

from __future__ import annotations

import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from amr_gym import paper
from amr_gym.baselines.lqg import LQGWeights, loop_margins
from amr_gym.baselines.lqg_delay import LQGDelayController
from amr_gym.baselines.pid import PIDController
from amr_gym.bench.batched import evaluate_batched
from amr_gym.bench.protocol import CONDITIONS
from amr_gym.bench.protocol_v2 import V2_VALIDATION_TRACKS
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.linearisation import kinematic_model
from amr_gym.utils.atomic import write_text

SEEDS = (0, 1)


def entries() -> dict:
    """The controllers compared, by name."""
    lqg = LQGDelayController(design_latency=None, model=kinematic_model(), weights=LQGWeights())
    return {"PID": PIDController(), "LQG": lqg, "LQG-delay": LQGDelayController()}


def shifted(latency: int = 2, lag: float = 1.0, speed: float = 1.0) -> RobotParameters:
    """The nominal robot with a total latency, a motor-lag and a speed factor (as protocol
    v2's ``_shift_block`` shifts it).
    """
    r = RobotParameters()
    return replace(
        r,
        latency_frames=latency,
        motor_time_constant=r.motor_time_constant * lag,
        nominal_speed=r.nominal_speed * speed,
    )


#: Table name -> (column labels, robots).
CURVES: dict[str, tuple[list[str], list[RobotParameters]]] = {
    "total latency, frames": ([str(n) for n in range(8)], [shifted(n) for n in range(8)]),
    "motor lag, x nominal": (["1", "2", "3", "4"], [shifted(lag=f) for f in (1, 2, 3, 4)]),
    "speed, x nominal": (
        ["1", "1.15", "1.3", "1.45"],
        [shifted(speed=f) for f in (1.0, 1.15, 1.3, 1.45)],
    ),
    "lag x2 + latency 4": (["lag x2, latency 4"], [shifted(4, 2.0)]),
}


#: The design choice and the reading of the tables (their numbers are this run's).
NOTES = [
    "## The design and why",
    "",
    "`LQG-delay` (`amr_gym/baselines/lqg_delay.py`) is the LQG's own filter and regulator",
    "(disturbance state for the curve voltage, delay states, LQR) on the nominal robot's",
    "linearisation with a **3-frame** predictor instead of 2, and retuned weights",
    "(`y_max` 3.5 px, `q_u` 1.5e-4 V^2, `q_d` 1.25e-6 V^2 per step). A predictor one frame",
    "longer than the nominal robot's puts the nominal robot one frame short of the model and",
    "total latency 5 two frames past it; with a crossover 1 rad/s lower than the LQG's and",
    "6 degrees more phase margin, the delay margin is 3.1 frames instead of 2.3. Of the",
    "brief's options it is the smallest change to a tested design, it stays linear and",
    "time-invariant (margins, poles and the batch twin are exact), and it needs only the",
    "nominal model. Selection: random searches (about 1000 designs) on training tracks",
    "(`generated-0..7` and one track of each other v2 training family) under the nominal",
    "robot and the shifts, then the five best run once on these validation tracks (seed 0);",
    "details in the module's docstring. These validation numbers therefore include the",
    "selection step: they are not test numbers.",
    "",
    "Tried and dropped (scratch scripts): predictors for 4 and 5 frames (they lose the",
    "nominal robot, or cost about 9 px on it); a 2-frame predictor with weights that keep",
    "latency 5 (about 8 px worse nominally); an online delay estimate (a bank of Kalman",
    "filters for 2-6 frames, the applied controller switched once the 2-frame filter's",
    "innovations exceed the best one's): on curves the linearisation's error (innovations of",
    "7-8 px RMS) swamps the delay's signature, so thresholds that caught latency 5 in time",
    "also switched in a third of the nominal episodes.",
    "",
    "## Reading",
    "",
    "- Nominally LQG-delay tracks better than the LQG and the PID, and it completes every lap",
    "  wherever the PID does: total latency 0-5, motor lag x1-x4, speed x1-x1.45, lag x2 with",
    "  latency 4 (the LQG loses latency 5 and half of lag x2 + latency 4).",
    "- At total latency 5 it is at the edge of its margin (linear model: phase margin 1.8",
    "  degrees) and tracks a little worse than the PID there. Nobody keeps latency 6 or 7.",
    "- Costs: the step-to-step change of dV is about twice the LQG's and 3-4 times the",
    "  PID's (it amplifies the 1 px noise more), and the loop tolerates less gain reduction",
    "  (0.23x against the LQG's 0.055x). With 1 frame of latency the loop keeps 1.06x of",
    "  gain increase at high frequency (over-prediction by 2 frames); stable, as on every",
    "  robot of the calibration ensemble (tested).",
    "",
]


def _cell(rows: list[dict]) -> str:
    laps = 100 * np.mean([r["completed"] for r in rows])
    return f"{laps:.0f} / {np.median([r['rms_error_px'] for r in rows]):.1f}"


def curve_tables(tracks, progress) -> tuple[list[str], dict]:
    """Markdown tables of every curve; and the nominal rows of each entry."""
    lines, done = [], {}
    for title, (labels, robots) in CURVES.items():
        lines += [f"### {title}", "", "| entry | " + " | ".join(labels) + " |"]
        lines.append("|---|" + "---|" * len(labels))
        for name, controller in entries().items():
            cells = []
            for robot in robots:
                if (name, robot) not in done:  # the nominal robot heads three curves
                    kwargs = {**CONDITIONS, "robot": asdict(robot)}
                    done[name, robot] = evaluate_batched(
                        controller, tracks=tracks, seeds=SEEDS, name=name, env_kwargs=kwargs
                    )
                    progress.update(1)
                cells.append(_cell(done[name, robot]))
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    nominal = {name: done[name, RobotParameters()] for name in entries()}
    return lines, nominal


def write_report(path: str | Path = "results/lqg_delay.md") -> Path:
    """Run everything and write the report (all or nothing)."""
    tracks = list(V2_VALIDATION_TRACKS)
    start = time.perf_counter()
    robots = {robot for _, rs in CURVES.values() for robot in rs}
    total = len(entries()) * len(robots)
    with tqdm(total=total, desc="lqg-delay report") as bar:
        tables, nominal = curve_tables(tracks, bar)
    elapsed = time.perf_counter() - start
    margins = []
    for name in ("LQG", "LQG-delay"):
        m = loop_margins(entries()[name].design, kinematic_model())
        margins.append(
            f"| {name} | {m['phase_margin_deg']:.1f} | {m['crossover_rad_s']:.2f} | "
            f"{np.radians(m['phase_margin_deg']) / m['crossover_rad_s'] / paper.TS:.2f} | "
            f"{m['gain_low']:.3f}x - {m['gain_high']:.2f}x |"
        )
    effort = [
        f"| {name} | {np.mean([r['rms_dv'] for r in rows]):.3f} | "
        f"{np.mean([r['smoothness_dv'] for r in rows]):.3f} |"
        for name, rows in nominal.items()
    ]
    lines = [
        "# LQG-delay: a delay-aware classical entry (issue 22, item 1)",
        "",
        "Generated by `python -m amr_gym.workflow.lqg_delay_report` "
        f"({elapsed:.0f} s, batched: `evaluate_batched`).",
        f"Tracks: the v2 validation split (`V2_VALIDATION_TRACKS`, {len(tracks)} tracks, "
        f"seeds {list(SEEDS)}),",
        "protocol noise (1 px, start offset 10 px). Cells: laps completed % / median RMS",
        "centroid error (px) over all episodes. Latency is the robot's total (the nominal",
        "robot has 2 frames). No test track, test seed or calibration track is run.",
        "",
        *tables,
        "### Loop on the nominal robot's model (2 frames)",
        "",
        "| entry | phase margin, deg | crossover, rad/s | delay margin, frames | "
        "stable loop gains |",
        "|---|---|---|---|---|",
        *margins,
        "",
        "### Control effort, nominal robot (mean over episodes)",
        "",
        "| entry | RMS dV, V | RMS step change of dV, V |",
        "|---|---|---|",
        *effort,
        "",
        *NOTES,
    ]
    return write_text(path, "\n".join(lines))


if __name__ == "__main__":
    print(write_report())
