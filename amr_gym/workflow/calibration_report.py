"""Writes ``results/calibration.md`` and ``results/calibration/*.png``: the fit of the
kinematic plant to ``G_ol``, the physical parameters, and the paper's results on the
kinematic plant (regenerate with ``python -m amr_gym.cli.calibrate``).
"""

from __future__ import annotations

import math
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import control
import numpy as np

from amr_gym import paper
from amr_gym.plants.base import RobotParameters
from amr_gym.utils import atomic
from amr_gym.workflow import calibration as cal
from amr_gym.world.camera import CameraParameters

_REASONS = {
    "wheel_base": "a laptop (about 0.35 m wide) with a screwdriver drive and wheel on each "
    "side (estimate, fixed)",
    "nominal_speed": "solved: the speed at which camera and motors give G_ol's gain and "
    "look-ahead; a competition robot's pace (shared with the identified plant)",
    "metres_per_pixel": "solved: 1 / c_e of the camera; shared pixel scale of both plants",
    "dead_zone": "static friction of a screwdriver gear motor (estimate, fixed)",
    "motor_time_constant": "solved: the fitted lag of a small geared motor",
    "latency_frames": "USB webcam and Simulink on Windows XP: about 100 ms (fixed from the "
    "hardware: the fit cannot tell latency from lag)",
    "height": "webcam on top of the laptop's lid (estimate, fixed)",
    "mount_x": "lens just ahead of the wheel axle (estimate, fixed)",
    "tilt": "solved: the webcam looks down at the floor just ahead",
    "focal_px": "a 50 degree webcam at 320 x 240 (estimate, fixed)",
    "width_px": "the paper's 320 columns (Fig. 11)",
    "height_px": "a 4:3 webcam mode",
    "min_line_pixels": "fewer line pixels than this count as line lost",
}


def _bode_png(path: Path, w: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = cal.response(cal.identified_tf(), w)
    k = cal.response(cal.kinematic_tf(), w, cal.kinematic_delay())
    lo, hi = cal.crossover_band()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for ax in (ax1, ax2):
        ax.axvspan(lo, hi, color="0.9", label="lead crossover / 2 .. x 2")
        ax.grid(True, which="both", alpha=0.3)
    ax1.semilogx(w, 20 * np.log10(np.abs(g)), "k", label="G_ol (paper, identified)")
    ax1.semilogx(w, 20 * np.log10(np.abs(k)), "C1--", label="kinematic plant, linearised")
    ax1.set_ylabel("magnitude [dB px/V]")
    ax1.legend()
    ax2.semilogx(w, np.degrees(np.unwrap(np.angle(g))), "k")
    ax2.semilogx(w, np.degrees(np.unwrap(np.angle(k))), "C1--")
    ax2.set_ylabel("phase [deg]")
    ax2.set_xlabel("frequency [rad/s]")
    fig.suptitle("dV -> centroid: identified model vs calibrated kinematic plant")
    fig.tight_layout()
    atomic.save_figure(path, fig, dpi=110)
    plt.close(fig)


def _closed_loop_section(out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from amr_gym.baselines.classical import LeadCompensator, PController
    from amr_gym.workflow import experiments

    lines = ["## The paper's results on the kinematic plant", ""]
    lines += [
        "### One lap of `competition` (Sec. V)",
        "",
        "| controller | end | completion | RMS error [px] | max error [px] | RMS dV [V] |",
        "|---|---|---|---|---|---|",
    ]
    fig, ax = plt.subplots(figsize=(8, 3))
    for controller in (PController(), LeadCompensator()):
        ep = experiments.competition_lap(controller, plant="kinematic", name=controller.name)
        row = ep.row
        err = ep.centroid_px - paper.REFERENCE_PX
        lines.append(
            f"| {controller.name} | {row['end']} | {row['completion']:.3f} | "
            f"{row['rms_error_px']:.1f} | {np.max(np.abs(err)):.1f} | "
            f"{np.sqrt(np.mean(ep.dv**2)):.4f} |"
        )
        ax.plot(
            np.arange(ep.centroid_px.size) * paper.TS, ep.centroid_px, label=controller.name, lw=1
        )
    ax.axhline(paper.REFERENCE_PX, color="k", lw=0.5)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("centroid [px]")
    ax.legend()
    fig.tight_layout()
    atomic.save_figure(out / "calibration" / "competition.png", fig, dpi=110)
    plt.close(fig)
    lines += ["", "![competition](calibration/competition.png)", ""]
    lines += _paper_conditions()

    lines += [
        f"### Reference step of {experiments.STEP_PX:.0f} px on `straight` (Fig. 12)",
        "",
        "| controller | overshoot [%] | 5 % settling [s] | rise 10-90 % [s] | "
        "crossings | RMS error 15-20 s after [px] | RMS nonlinear - linear [px] |",
        "|---|---|---|---|---|---|---|",
    ]
    fig, ax = plt.subplots(figsize=(8, 3.5))
    lead_z = paper.LEAD_GAIN * control.tf(list(paper.LEAD_Z_NUM), list(paper.LEAD_Z_DEN), paper.TS)
    p_z = control.tf([paper.K_P], [1.0], paper.TS)
    for controller, ctf in ((PController(), p_z), (LeadCompensator(), lead_z)):
        t, centroid, reference, m = experiments.reference_step(
            controller, plant="kinematic", name=controller.name
        )
        linear = cal.linear_closed_loop(ctf, t, reference)
        gap = float(np.sqrt(np.mean((centroid - linear) ** 2)))
        lines.append(
            f"| {controller.name} | {m.overshoot_pct:.1f} | {m.settling_time_s:.2f} "
            f"| {m.rise_time_s:.2f} | {m.oscillations} | {m.steady_error_px:.2f} "
            f"| {gap:.2f} |"
        )
        ax.plot(t, centroid, label=f"{controller.name} (kinematic plant)", lw=1)
        ax.plot(t, linear, "--", lw=0.8, label=f"{controller.name} (linearisation)")
    ax.plot(t, reference, "k", lw=0.5, label="reference")
    ax.set_xlim(0, 30)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("centroid [px]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    atomic.save_figure(out / "calibration" / "step.png", fig, dpi=110)
    plt.close(fig)
    lines += [
        "",
        "The last column compares the nonlinear env with the discrete closed loop "
        "of the linearisation: the linearisation is what the simulator does.",
        "",
        "![step](calibration/step.png)",
        "",
    ]
    return lines


def loop_margins() -> dict[str, dict[str, tuple[float, float, float]]]:
    """Discrete (ZOH at Ts) loops of P and lead on both plants: (phase margin deg, gain
    margin dB, largest closed-loop pole modulus).
    """
    lead_z = paper.LEAD_GAIN * control.tf(list(paper.LEAD_Z_NUM), list(paper.LEAD_Z_DEN), paper.TS)
    p_z = control.tf([paper.K_P], [1.0], paper.TS)
    plants = {
        "identified": control.c2d(cal.identified_tf(), paper.TS, "zoh"),
        "kinematic": cal.discrete_plant(),
    }
    out: dict[str, dict[str, tuple[float, float, float]]] = {}
    for name, plant in plants.items():
        out[name] = {}
        for label, c in (("P", p_z), ("lead", lead_z)):
            gm, pm, *_ = control.stability_margins(c * plant, method="frd")
            pole = float(np.max(np.abs(control.feedback(c * plant, 1).poles())))
            out[name][label] = (float(pm), float(20 * np.log10(gm)), pole)
    return out


def _margins_table(margins) -> list[str]:
    lines = [
        "| plant | P: PM [deg] | P: GM [dB] | P: max pole | lead: PM [deg] | "
        "lead: GM [dB] | lead: max pole |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, m in margins.items():
        (ppm, pgm, pp), (lpm, lgm, lp) = m["P"], m["lead"]
        lines.append(
            f"| {name} | {ppm:.1f} | {pgm:.1f} | {pp:.4f} | {lpm:.1f} | {lgm:.1f} | {lp:.4f} |"
        )
    return lines


def _inner_loop_curvature() -> float:
    """|curvature| of the reference line on ``competition``'s tighter loop, 1/m."""
    from amr_gym.world.tracks import make_track

    return make_track("competition").max_abs_curvature


def _inner_loop_dv() -> float:
    """dV that holds the calibrated robot on that loop (volts)."""
    return RobotParameters().curvature_voltage(_inner_loop_curvature())


def _sensitivity_cases() -> list[tuple[str, RobotParameters, dict]]:
    """One physical parameter changed at a time (not recalibrated): label, robot, env
    keyword changes.
    """
    r = RobotParameters()
    robots: list[tuple[str, dict[str, Any]]] = [
        ("defaults", {}),
        ("dead_zone - 0.05 V", {"dead_zone": r.dead_zone - 0.05}),
        ("dead_zone + 0.05 V", {"dead_zone": r.dead_zone + 0.05}),
        ("wheel_base - 0.02 m", {"wheel_base": r.wheel_base - 0.02}),
        ("wheel_base + 0.02 m", {"wheel_base": r.wheel_base + 0.02}),
        ("nominal_speed x 0.9", {"nominal_speed": r.nominal_speed * 0.9}),
        ("nominal_speed x 1.1", {"nominal_speed": r.nominal_speed * 1.1}),
        ("motor_time_constant x 1.5", {"motor_time_constant": r.motor_time_constant * 1.5}),
        ("latency_frames - 1", {"latency_frames": r.latency_frames - 1}),
    ]
    envs: list[tuple[str, dict[str, Any]]] = [
        ('centroid_method="raster"', {"centroid_method": "raster"}),
        ('centroid_method="threshold"', {"centroid_method": "threshold"}),
        ("physics_substeps=5", {"physics_substeps": 5}),
    ]
    out: list[tuple[str, RobotParameters, dict[str, Any]]] = [
        (label, replace(r, **changes), {}) for label, changes in robots
    ]
    return out + [(label, r, changes) for label, changes in envs]


def _sensitivity_rows() -> list[str]:
    import gymnasium as gym

    from amr_gym.baselines.classical import LeadCompensator, PController
    from amr_gym.bench.evaluation import run_episode

    rows = []
    for label, robot, env_changes in _sensitivity_cases():
        cells = []
        for controller in (PController(), LeadCompensator()):
            env = gym.make(
                "AMRTrack-v0",
                track="competition",
                robot=robot,
                **env_changes,
            )
            r = run_episode(controller, env, seed=0, name=controller.name).row
            cells.append(f"{r['end']} at {r['completion']:.2f}, max {r['max_error_px']:.0f} px")
        rows.append(f"| {label} | {cells[0]} | {cells[1]} |")
    return rows


def _paper_conditions() -> list[str]:
    """Why P loses the line and the lead does not, and how robust that is."""
    margins = loop_margins()
    kappa = _inner_loop_curvature()
    lines = [
        "Loop margins, discrete (zero-order hold at Ts, latency included: the env's loop):",
        "",
        *_margins_table(margins),
        "",
        "Why P loses the line. The tight loop of `competition` (the reference line's "
        f"radius {1 / kappa:.2f} m) asks for the turn rate `v kappa`, i.e. "
        f"dV = kappa b (V_nominal - dead_zone) / 2 = {_inner_loop_dv():.3f} V "
        "(`RobotParameters.curvature_voltage`, the identified plant's curvature "
        "disturbance too). Both controllers have the DC gain "
        f"{paper.K_P} V/px, so both settle on the loop with a centroid error of dV / K = "
        f"{_inner_loop_dv() / paper.K_P:.0f} px (the plateau of the figure). Entering the "
        "loop is a step of that size: the lead overshoots it a little and completes the "
        "lap; P, with its small margin "
        f'({margins["kinematic"]["P"][0]:.1f} deg; the paper: "the stability margin '
        'associated with the proportional controller was very small"), overshoots it '
        "past the edge of the image and loses the line.",
        "",
        "How robust that is: one parameter changed at a time (not recalibrated), one lap each:",
        "",
        "| change | P | lead |",
        "|---|---|---|",
        *_sensitivity_rows(),
        "",
    ]
    return lines


def write(out: Path, *, closed_loop: bool = True) -> Path:
    """Write the report into ``out``; returns the Markdown path."""
    (out / "calibration").mkdir(parents=True, exist_ok=True)
    w = cal.frequencies(200)
    _bode_png(out / "calibration" / "bode.png", w)
    solved = cal.calibrate()
    lo, hi = cal.crossover_band()
    q = cal.quality()
    c_e, c_psi = cal.camera_sensitivities()
    robot, camera = RobotParameters(), CameraParameters()
    lines = [
        "# Calibration of the kinematic plant to the identified G_ol",
        "",
        "Regenerate with `python -m amr_gym.cli.calibrate` (method: `amr_gym/calibration.py`).",
        "",
        "## Fit of the defaults",
        "",
        f"Lead loop crossover (G_c G_ol): {cal.lead_crossover():.2f} rad/s; "
        f"crossover band {lo:.2f} .. {hi:.2f} rad/s.",
        "",
        "| band | worst magnitude error [dB] | worst phase error [deg] |",
        "|---|---|---|",
        f"| crossover {lo:.2f} .. {hi:.2f} rad/s | {q.crossover_db:.2f} | {q.crossover_deg:.2f} |",
        f"| {cal.FIT_BAND[0]} .. {cal.FIT_BAND[1]} rad/s | {q.band_db:.2f} | {q.band_deg:.2f} |",
        "",
        f"Stated band (tested): crossover errors <= {cal.STATED_MAX_DB} dB and "
        f"<= {cal.STATED_MAX_DEG} deg. Below about 1 rad/s the magnitudes part: G_ol has an "
        "unstable real pole (+0.777 rad/s) that no kinematic double integrator has; the "
        "closed-loop identification is least reliable there too.",
        "",
        "![bode](calibration/bode.png)",
        "",
        "## Structural fits per latency",
        "",
        "`K (a s + 1) / (s^2 (tau s + 1)) exp(-s n Ts)` fitted to G_ol(jw):",
        "",
        "| latency n [frames] | K [px/(V s^2)] | a = L/v [s] | tau [s] | crossover dB | "
        "crossover deg | band dB | band deg |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for f in solved.fits:
        mark = " (chosen)" if f is solved.chosen else ""
        lines.append(
            f"| {f.latency_frames}{mark} | {f.gain:.0f} | {f.lookahead_time:.3f} | "
            f"{f.tau:.3f} | {f.quality.crossover_db:.2f} | "
            f"{f.quality.crossover_deg:.2f} | {f.quality.band_db:.2f} | "
            f"{f.quality.band_deg:.2f} |"
        )
    lines += [
        "",
        "## Physical parameters",
        "",
        f"Camera sensitivities of the defaults: c_e = {c_e:.1f} px/m, c_psi = {c_psi:.1f} "
        f"px/rad, look-ahead L = c_psi/c_e = {c_psi / c_e:.3f} m; field of view "
        f"{math.degrees(camera.hfov):.1f} x {math.degrees(camera.vfov):.1f} deg; motor gain "
        f"{robot.motor_gain:.3f} m/s/V, turn gain {robot.turn_gain:.2f} rad/s/V.",
        "",
        "| parameter | default | calibration | physical reason |",
        "|---|---|---|---|",
    ]
    for obj, new in ((robot, solved.robot), (camera, solved.camera)):
        for fld in fields(obj):
            a, b = getattr(obj, fld.name), getattr(new, fld.name)
            fmt = (lambda x: f"{x:.4g}") if isinstance(a, float) else str
            lines.append(
                f"| `{type(obj).__name__}.{fld.name}` | {fmt(a)} | {fmt(b)} | "
                f"{_REASONS.get(fld.name, '')} |"
            )
    lines += [
        "",
        "The calibration (`amr_gym/calibration.py`, module doc) fixes the latency from "
        "the hardware: the fit without latency is a little closer (cost above) but "
        "explains G_ol's phase by a 0.73 s motor lag and a look-ahead time no webcam "
        "looking down from a laptop reaches.",
        "",
    ]
    if closed_loop:
        lines += _closed_loop_section(out)
    path = out / "calibration.md"
    atomic.write_text(path, "\n".join(lines) + "\n")
    return path


def write_report(out_dir: str | Path = "results", *, closed_loop: bool = True) -> Path:
    """Write ``calibration.md`` and ``calibration/*.png`` into ``out_dir``; returns the
    Markdown path.
    """
    return write(Path(out_dir), closed_loop=closed_loop)
