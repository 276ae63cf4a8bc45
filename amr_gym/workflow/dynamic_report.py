"""Writes ``results/dynamic/README.md`` and ``results/dynamic/bode.png``: the dynamic
plant's physical parameters, its linearisation against the paper's ``G_ol`` (analytic and
identified from the pymunk simulation), the fits and the conflict they show, and P
against lead on ``competition`` on this plant (``amr-gym calibrate-dynamic``).
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np

from amr_gym import paper
from amr_gym.bench.scoring import write_atomic
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.drivetrain import DynamicParameters
from amr_gym.workflow import calibration as cal
from amr_gym.workflow import dynamic_calibration as dcal


def _centroid_response(params, robot, w, turn) -> np.ndarray:
    """``G_dyn(jw)`` from a turn-rate response: camera kinematics and latency are exact."""
    c_e, c_psi = cal.camera_sensitivities(None, robot)
    s = 1j * np.asarray(w)
    v = params.steady_speed(paper.V_NOMINAL)
    return turn * (c_psi * s + c_e * v) / s**2 * np.exp(-s * robot.latency_frames * paper.TS)


def _bode_png(path: Path, params, robot, measured: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = cal.frequencies()
    wid = np.array(dcal.ID_FREQUENCIES)
    curves = [
        ("G_ol (paper, identified)", cal.response(cal.identified_tf(), w), "k"),
        ("kinematic plant", cal.response(cal.kinematic_tf(), w, cal.kinematic_delay()), "C1--"),
        (
            "dynamic plant, linearised",
            cal.response(dcal.linearisation(params, robot), w, robot.latency_frames * paper.TS),
            "C0",
        ),
    ]
    points = _centroid_response(params, robot, wid, measured)
    lo, hi = cal.crossover_band()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for ax in (ax1, ax2):
        ax.axvspan(lo, hi, color="0.9", label="lead crossover / 2 .. x 2")
        ax.grid(True, which="both", alpha=0.3)
    for label, g, style in curves:
        ax1.semilogx(w, 20 * np.log10(np.abs(g)), style, label=label)
        ax2.semilogx(w, np.degrees(np.unwrap(np.angle(g))) % 360 - 360, style)
    ax1.semilogx(wid, 20 * np.log10(np.abs(points)), "C0o", label="dynamic plant, sine tests")
    ax2.semilogx(wid, np.degrees(np.angle(points)) % 360 - 360, "C0o")
    ax1.set_ylabel("magnitude [dB px/V]")
    ax1.legend(fontsize=8)
    ax2.set_ylabel("phase [deg]")
    ax2.set_xlabel("frequency [rad/s]")
    fig.suptitle("dV -> centroid: identified model vs the dynamic plant")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _parameter_rows(params: DynamicParameters, robot: RobotParameters) -> list[str]:
    b = robot.wheel_base
    derived = [
        ("steady speed at V_nominal [m/s]", params.steady_speed(paper.V_NOMINAL)),
        ("dead-zone (breakaway voltage) [V]", params.dead_zone),
        ("speed per volt above it [m/s/V]", params.speed_per_volt),
        ("turn gain [rad/s/V]", params.turn_gain(b)),
        ("steering lag tau [s]", params.steering_time_constant(b)),
        ("spin inertia at the rim, per wheel [kg]", params.wheel_mass),
        (
            "load per driven wheel / caster [N]",
            f"{params.wheel_load:.2f} / {params.caster_load:.2f}",
        ),
    ]
    lines = ["| parameter | value |", "|---|---|"]
    lines += [f"| `{f.name}` | {getattr(params, f.name):.4g} |" for f in fields(params)]
    lines += ["", "| derived | value |", "|---|---|"]
    lines += [f"| {k} | {v if isinstance(v, str) else f'{v:.4g}'} |" for k, v in derived]
    return lines


def _fit_rows(result: dcal.DynamicCalibration) -> list[str]:
    lines = [
        "| latency [frames] | free | bounds | gear ratio | R [ohm] | v [m/s] | tau [s] "
        "| crossover dB | crossover deg | band dB | band deg |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for k, f in enumerate(result.fits):
        p, q = f.params, f.quality
        mark = " (used)" if k == 0 else ""
        lines.append(
            f"| {f.latency_frames}{mark} | {', '.join(f.free)} | "
            f"{'physical' if f.bounded else 'none'} | {p.gear_ratio:.1f} | {p.resistance:.3f} | "
            f"{p.steady_speed(paper.V_NOMINAL):.3f} | "
            f"{p.steering_time_constant(RobotParameters().wheel_base):.3f} | "
            f"{q.crossover_db:.2f} | {q.crossover_deg:.1f} | {q.band_db:.2f} | {q.band_deg:.1f} |"
        )
    return lines


def _competition_rows() -> list[str]:
    from amr_gym.baselines.classical import LeadCompensator, PController
    from amr_gym.workflow import experiments

    lines = [
        "| plant | controller | end | completion | RMS error [px] | max error [px] |",
        "|---|---|---|---|---|---|",
    ]
    for plant in ("dynamic", "kinematic"):
        for controller in (PController(), LeadCompensator()):
            ep = experiments.competition_lap(controller, plant=plant, name=controller.name)
            row, err = ep.row, ep.centroid_px - paper.REFERENCE_PX
            lines.append(
                f"| {plant} | {controller.name} | {row['end']} | {row['completion']:.3f} | "
                f"{row['rms_error_px']:.1f} | {np.max(np.abs(err)):.1f} |"
            )
    return lines


def _leaderboard_rows(out: Path) -> list[str]:
    """The summary table of ``leaderboard/leaderboard.md`` under ``out``, if it was run."""
    path = out / "leaderboard" / "leaderboard.md"
    command = "`amr-gym leaderboard --plant dynamic --out results/dynamic`"
    if not path.exists():
        return [f"Not run yet: {command}.", ""]
    table = [line for line in path.read_text(encoding="utf-8").splitlines() if line[:1] == "|"]
    return [
        f"From `leaderboard/leaderboard.md` ({command}: 9 held-out tracks x 5 seeds, "
        "1 px of noise):",
        "",
        *table,
        "",
        "PPO was trained on the kinematic plant (its zip says so; the leaderboard warns): "
        "on this slower plant (0.8 m/s, a 0.17 s steering lag against 35 ms) its "
        "high-gain policy does not transfer. P, lead and PID rank as on the kinematic "
        "plant.",
        "",
    ]


def _slip_section() -> list[str]:
    from amr_gym.workflow import dynamic_slip as slip

    return [
        "`conditions=World(robot, friction_patches=(FrictionPatch(...),))` (or the preset "
        '`conditions="slippery"`, one patch drawn on a curve with `mu_scale` 0.03-0.08): '
        "each tyre's friction limit is `mu_scale mu N` where its contact point lies on "
        f"the patch. One patch {slip.PATCH_LENGTH:g} m x {slip.PATCH_WIDTH:g} m on the "
        "line, one lap from the start, seed 0 (`amr_gym/workflow/dynamic_slip.py`):",
        "",
        *slip.slip_rows(),
        "",
        "At the nominal 0.80 m/s the curves ask for "
        f"{slip.demand_g(1 / 0.31):.3f} g (first curve, R = 3.2 m) and "
        f"{slip.demand_g(1.75):.3f} g (tight loop, R = 1.75 m), the controllers' "
        "weaving up to about 0.05 g: a floor that is merely wet (mu 0.3) or even greasy "
        "(0.06) does not make this slow robot skid. Only near-ice friction (mu below about "
        "0.045) does: the tyres slide sideways, the lateral acceleration is capped at "
        "`mu g` (tests/test_dynamic_slip.py), the camera loses the line, and the lead "
        "loses the lap it completes on a dry floor. On the first curve P skids off at mu "
        "0.03 where the lead still holds the line; in the tight loop only the lead is "
        "affected: P loses the line there on a dry floor too (at s = 28.4 m), a second "
        "and a half after it reaches the patch.",
        "",
    ]


def write_report(out_dir: str | Path = "results") -> Path:
    """Write ``dynamic/README.md`` and ``dynamic/bode.png`` under ``out_dir``."""
    out = Path(out_dir) / "dynamic"
    out.mkdir(parents=True, exist_ok=True)
    robot, params = RobotParameters(), DynamicParameters()
    result = dcal.calibrate(robot)
    measured = dcal.identified_turn_response(params, robot)
    analytic = np.array([complex(dcal.turn_tf(params, robot)(1j * w)) for w in dcal.ID_FREQUENCIES])
    _bode_png(out / "bode.png", params, robot, measured)
    q = dcal.quality(params, robot)
    lines = [
        '# The dynamic plant (`plant="dynamic"`)',
        "",
        "Regenerate with `amr-gym calibrate-dynamic` (model: `amr_gym/plants/dynamic.py`, "
        "parameters and closed forms: `amr_gym/plants/drivetrain.py`, calibration: "
        "`amr_gym/workflow/dynamic_calibration.py`; every choice and source is in their "
        "module docstrings).",
        "",
        "## Parameters (defaults)",
        "",
        *_parameter_rows(params, robot),
        "",
        "Shared with the kinematic plant: wheel base, camera, latency "
        f"({robot.latency_frames} frames), centroid path.",
        "",
        "## Linearisation against G_ol",
        "",
        f"Crossover band {cal.crossover_band()[0]:.2f} .. {cal.crossover_band()[1]:.2f} rad/s; "
        f"stated band of the kinematic plant: {cal.STATED_MAX_DB} dB / {cal.STATED_MAX_DEG} deg.",
        "",
        f"Defaults: worst crossover errors **{q.crossover_db:.2f} dB, {q.crossover_deg:.1f} "
        f"deg** (0.5-10 rad/s: {q.band_db:.2f} dB, {q.band_deg:.1f} deg). "
        + (
            "**The stated band is not met**: see the conflict below."
            if q.crossover_db > cal.STATED_MAX_DB or q.crossover_deg > cal.STATED_MAX_DEG
            else "Within the stated band."
        ),
        "",
        "![bode](bode.png)",
        "",
        "Numerical check of the analytic linearisation (sines of 0.1 V into the pymunk "
        "simulation, turn rate's first harmonic, zero-order hold divided out):",
        "",
        "| w [rad/s] | simulated / analytic, magnitude | phase [deg] |",
        "|---|---|---|",
        *[
            f"| {w:.1f} | {abs(m / a):.4f} | {np.degrees(np.angle(m / a)):+.2f} |"
            for w, m, a in zip(dcal.ID_FREQUENCIES, measured, analytic, strict=True)
        ],
        "",
        "## Fits",
        "",
        *_fit_rows(result),
        "",
        "The conflict. `tau = R k_v^2 m_eq`: the camera fixes the speed per volt `k_v` "
        "(through the gain and the look-ahead), the chassis the steering inertia `m_eq`, "
        "so only the circuit resistance is left. G_ol with two frames of latency asks for "
        "tau near 35 ms, i.e. R near 0.03 ohm (last row), less than the motor's winding "
        "alone; at the physical lower bound (0.15 ohm) and the estimate (0.25 ohm) the "
        "phase near crossover is 25-32 deg short. We keep the physics (R = 0.25 ohm, "
        "the gear ratio fitted): a 3.5 kg robot on 1.5 V screwdriver motors is a slower "
        "plant than the one the paper identified, or its webcam was faster than the two "
        "frames the kinematic calibration assumed (one frame or none comes closer).",
        "",
        "## P against lead on `competition` (Sec. V), reported as it is",
        "",
        *_competition_rows(),
        "",
        "Not a tuning target: nothing above was fitted to these laps. The paper's "
        "outcome holds on this plant too: P loses the line entering the tight loop, "
        "the lead completes the lap.",
        "",
        "## A slippery patch on a curve (a condition), reported as it is",
        "",
        *_slip_section(),
        "## Leaderboard on this plant",
        "",
        *_leaderboard_rows(out),
    ]
    return write_atomic(out / "README.md", "\n".join(lines))
