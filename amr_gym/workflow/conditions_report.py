"""Writes ``results/conditions.md`` and ``results/conditions/*``: the calibration ensemble,
each condition preset's distribution, and the paper's P and lead on ``competition``
across the ensemble (regenerate with ``amr-gym conditions``).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import fields
from pathlib import Path

import numpy as np
from tqdm import tqdm

from amr_gym.plants.base import RobotParameters
from amr_gym.plants.conditions import PRESETS, Conditions
from amr_gym.plants.ensemble import ensemble_metadata, load_ensemble
from amr_gym.workflow import calibration as cal
from amr_gym.workflow import ensemble as gen

#: Quantiles of the tables.
QUANTILES = (0.0, 0.05, 0.5, 0.95, 1.0)
#: Worlds drawn per preset for its distribution table.
PRESET_DRAWS = 500
#: Episodes per controller under the randomized and shifted presets.
PRESET_EPISODES = 100


def _member_values(member) -> dict[str, float]:
    r, c = member.robot, member.camera
    kappa = _tight_curvature()
    return {
        "wheel_base [m]": r.wheel_base,
        "dead_zone [V]": r.dead_zone,
        "motor_time_constant [s]": r.motor_time_constant,
        "latency_frames": r.latency_frames,
        "camera height [m]": c.height,
        "camera mount_x [m]": c.mount_x,
        "camera hfov [deg]": math.degrees(c.hfov),
        "nominal_speed [m/s] (solved)": r.nominal_speed,
        "camera tilt [deg] (solved)": math.degrees(c.tilt),
        "metres_per_pixel [mm] (solved)": 1e3 * r.metres_per_pixel,
        "curve dV on competition's loop [V]": r.curvature_voltage(kappa),
    }


def _tight_curvature() -> float:
    from amr_gym.world.tracks import make_track

    return make_track("competition").max_abs_curvature


def _quantile_table(columns: dict[str, np.ndarray]) -> list[str]:
    head = " | ".join(f"q{int(100 * q)}" for q in QUANTILES)
    lines = [f"| parameter | {head} |", "|---|" + "---|" * len(QUANTILES)]
    for name, values in columns.items():
        qs = np.quantile(np.asarray(values, dtype=float), QUANTILES)
        lines.append(f"| {name} | " + " | ".join(f"{q:.4g}" for q in qs) + " |")
    return lines


def ensemble_section() -> list[str]:
    """The ensemble: how it is made, its bounds and the accepted members' spread."""
    meta = ensemble_metadata()
    members = load_ensemble()
    latencies = [m.robot.latency_frames for m in members]
    lines = [
        "## The calibration ensemble",
        "",
        f"`{meta['command']}` ({meta['code_version']}; method: "
        "`amr_gym/workflow/ensemble.py`) drew "
        f"{meta['sobol']['draws']} points of a scrambled Sobol sequence (seed "
        f"{meta['sobol']['seed']}) over the free parameters below; for each it fitted the "
        "gain and look-ahead time of the linearisation to G_ol at that draw's lag and "
        "latency, solved the nominal speed and camera tilt that give them (as the "
        "calibration does) and kept the robot when its linearisation is within "
        f"{cal.STATED_MAX_DB} dB and {cal.STATED_MAX_DEG} deg of G_ol over the crossover "
        f"band ({cal.crossover_band()[0]:.2f}-{cal.crossover_band()[1]:.2f} rad/s), its "
        f"speed in {gen.SPEED_RANGE[0]}-{gen.SPEED_RANGE[1]} m/s and its camera axis "
        f"meeting the floor within {gen.MAX_AXIS_DISTANCE_M} m. "
        f"**{len(members)} of {meta['sobol']['draws']} draws are accepted**: "
        f"the ensemble in `amr_gym/plants/data/ensemble.json`.",
        "",
        "| free parameter | low | high | reason |",
        "|---|---|---|---|",
    ]
    for name, (low, high, reason) in meta["bounds"].items():
        lines.append(f"| {name} | {low:.4g} | {high:.4g} | {reason} |")
    lines += [
        "",
        "Latency is drawn as a real number and floored to whole frames. Members per "
        "latency: "
        + ", ".join(f"{n} frames: {latencies.count(n)}" for n in sorted(set(latencies)))
        + f" (the calibrated default has {RobotParameters().latency_frames}).",
        "",
        "Accepted members (quantiles):",
        "",
    ]
    columns: dict[str, list[float]] = {}
    for m in members:
        for key, value in _member_values(m).items():
            columns.setdefault(key, []).append(value)
    lines += _quantile_table({k: np.array(v) for k, v in columns.items()})
    lines += [
        "",
        "The fit pins three numbers of the loop (gain, look-ahead time, lag); the wheel "
        "base and dead-zone that set the curve voltage `kappa b (V_nominal - dead_zone) / 2` "
        "are free within their physical bounds, so the curve voltage spreads as the last "
        "row shows.",
        "",
    ]
    return lines


def _draw_worlds(conditions: Conditions, n: int) -> list:
    rng = np.random.default_rng(0)
    return [conditions.draw(rng) for _ in range(n)]


def preset_section() -> list[str]:
    """Each preset's definition and drawn distribution."""
    lines = [
        "## The presets",
        "",
        '`gym.make("AMRTrack-v0", conditions=name)`; uniform ranges `(low, high)`:',
        "",
        "| field | " + " | ".join(PRESETS) + " |",
        "|---|" + "---|" * len(PRESETS),
    ]
    for fld in fields(Conditions):
        cells = [str(getattr(c, fld.name)) for c in PRESETS.values()]
        lines.append(f"| {fld.name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Reasons. Randomized: two screwdriver motors of one model differ by a few percent "
        "in gain (asymmetry up to 5 %); a NiCd/NiMH screwdriver pack starts at 90-100 % "
        "and loses up to 3 % a minute under load; a USB webcam under Windows XP delivers "
        "a frame one period late now and then (10 %) and drops some (5 %); the "
        "threshold centroid of a real image is noisier than the ideal one (0.5-3 px). "
        "Shifted: an ensemble robot pushed outside what the fit allows: speed x1.15-1.3 "
        "(gain x1.3-1.7, beyond 2 dB), motor lag x2-3 (the audit's x2), wheel base "
        "x1.1-1.25, one more frame of latency, and two to three times the other effects.",
        "",
    ]
    ens_speed = np.array([m.robot.nominal_speed for m in load_ensemble()])
    ens_lag = np.array([m.robot.motor_time_constant for m in load_ensemble()])
    for name in ("randomized", "shifted"):
        worlds = _draw_worlds(PRESETS[name], PRESET_DRAWS)
        cols = {
            "nominal_speed [m/s]": [w.robot.nominal_speed for w in worlds],
            "motor_time_constant [s]": [w.robot.motor_time_constant for w in worlds],
            "wheel_base [m]": [w.robot.wheel_base for w in worlds],
            "dead_zone [V]": [w.robot.dead_zone for w in worlds],
            "latency_frames": [w.robot.latency_frames for w in worlds],
            "asymmetry": [w.asymmetry for w in worlds],
            "battery_start": [w.battery_start for w in worlds],
            "battery_sag_per_min": [w.battery_sag_per_min for w in worlds],
            "measurement_noise_px": [w.measurement_noise_px for w in worlds],
        }
        lines += [f"### `{name}`: {PRESET_DRAWS} drawn worlds", ""]
        lines += _quantile_table({k: np.array(v) for k, v in cols.items()})
        if name == "shifted":
            fits = [_fits(w) for w in worlds[:100]]
            speed = np.array(cols["nominal_speed [m/s]"])
            lag = np.array(cols["motor_time_constant [s]"])
            lines += [
                "",
                f"Of 100 shifted robots, {sum(fits)} still fit G_ol within the band (an "
                "ensemble member's does by construction). Outside the ensemble's range: "
                f"speed {np.mean(speed > ens_speed.max()):.0%}, motor lag "
                f"{np.mean(lag > ens_lag.max()):.0%}; each robot is shifted from its own "
                "member, so the shift is beyond the fit, not always beyond every member.",
            ]
        lines.append("")
    return lines


def _fits(world) -> bool:
    q = cal.quality(world.robot, world.camera)
    return q.crossover_db <= cal.STATED_MAX_DB and q.crossover_deg <= cal.STATED_MAX_DEG


def _lap(controller, **env_kwargs) -> dict:
    import gymnasium as gym

    from amr_gym.bench.evaluation import run_episode

    env = gym.make("AMRTrack-v0", track="competition", **env_kwargs)
    try:
        return run_episode(controller, env, seed=0, name=controller.name).row
    finally:
        env.close()


def ensemble_outcomes(progress: bool = True) -> list[dict]:
    """P and lead, one lap of ``competition`` on every member (nothing else drawn)."""
    from amr_gym.baselines.classical import LeadCompensator, PController
    from amr_gym.plants.conditions import World

    rows = []
    for m in tqdm(load_ensemble(), desc="ensemble laps", disable=not progress):
        row = {"member": m.index, **_member_values(m)}
        for controller in (PController(), LeadCompensator()):
            world = World(robot=m.robot, camera=m.camera, member=m.index)
            r = _lap(controller, conditions=world)
            row[f"{controller.name} end"] = r["end"]
            row[f"{controller.name} completion"] = r["completion"]
            row[f"{controller.name} rms_px"] = r["rms_error_px"]
        rows.append(row)
    return rows


def preset_outcomes(name: str, progress: bool = True) -> dict[str, float]:
    """Share of laps P and lead complete on ``PRESET_EPISODES`` seeds of a preset."""
    import gymnasium as gym

    from amr_gym.baselines.classical import LeadCompensator, PController
    from amr_gym.bench.evaluation import run_episode

    out = {}
    for controller in (PController(), LeadCompensator()):
        env = gym.make("AMRTrack-v0", track="competition", conditions=name)
        laps = [
            run_episode(controller, env, seed=seed, name=controller.name).row["end"] == "lap"
            for seed in tqdm(range(PRESET_EPISODES), desc=name, disable=not progress)
        ]
        out[controller.name] = float(np.mean(laps))
    return out


def _sensitivity_png(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in rows[0] if k not in ("member",) and not k.startswith(("P ", "lead "))]
    ncol = 4
    nrow = math.ceil(len(keys) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(13, 3 * nrow), sharey=True)
    for ax, key in zip(axes.flat, keys, strict=False):
        x = np.array([r[key] for r in rows], dtype=float)
        edges = np.unique(np.quantile(x, np.linspace(0, 1, 6)))
        for name, colour in (("P", "C3"), ("lead", "C0")):
            lap = np.array([r[f"{name} end"] == "lap" for r in rows], dtype=float)
            jitter = (0.04 if name == "lead" else -0.04) + np.zeros_like(x)
            ax.plot(x, lap + jitter, ".", color=colour, ms=2, alpha=0.4)
            if edges.size > 1:
                idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
                centres = [x[idx == i].mean() for i in range(edges.size - 1) if np.any(idx == i)]
                rates = [lap[idx == i].mean() for i in range(edges.size - 1) if np.any(idx == i)]
                ax.plot(centres, rates, "-o", color=colour, label=f"{name}: lap rate")
        ax.set_xlabel(key, fontsize=8)
        ax.set_ylim(-0.1, 1.1)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(keys) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    axes.flat[0].set_ylabel("lap completed (dots) / rate per quintile")
    fig.suptitle("P and lead on competition across the calibration ensemble: per parameter")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _write_csv(rows: list[dict], path: Path) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _outcome_notes(rows: list[dict]) -> list[str]:
    """Where P's outcome turns: the curve voltage, per latency, and the nominal robot."""
    key = "curve dV on competition's loop [V]"
    dv = np.array([r[key] for r in rows])
    lost = np.array([r["P end"] != "lap" for r in rows])
    lat = np.array([r["latency_frames"] for r in rows])
    per_latency = ", ".join(
        f"{n} frames: {np.mean(lost[lat == n]):.0%} of {np.sum(lat == n)}" for n in np.unique(lat)
    )
    nominal = RobotParameters().curvature_voltage(_tight_curvature())
    lines = [
        "",
        f"Where it turns: the curve voltage. P loses the lap on "
        f"{np.mean(lost[dv >= 0.15]):.0%} of the {np.sum(dv >= 0.15)} members whose loop "
        f"needs dV >= 0.15 V and on {np.mean(lost[dv < 0.15]):.0%} of the "
        f"{np.sum(dv < 0.15)} below (smallest dV at which P loses: "
        f"{dv[lost].min() if lost.any() else float('nan'):.3f} V); the calibrated nominal "
        f"robot needs {nominal:.3f} V, which {np.mean(dv >= nominal):.0%} of the members "
        f"reach or exceed. P loses, per latency: {per_latency}. The shares weigh every "
        "member alike: they are shares of the accepted draws of uniform priors over the "
        "bounds, not probabilities the paper's data give.",
        "",
    ]
    return lines


def outcomes_section(out: Path, progress: bool = True) -> list[str]:
    """P and lead across the ensemble and under the presets, with the figure."""
    rows = ensemble_outcomes(progress)
    (out / "conditions").mkdir(parents=True, exist_ok=True)
    _write_csv(rows, out / "conditions" / "ensemble_laps.csv")
    _sensitivity_png(rows, out / "conditions" / "sensitivity.png")
    n = len(rows)
    p_lap = np.array([r["P end"] == "lap" for r in rows])
    l_lap = np.array([r["lead end"] == "lap" for r in rows])
    presets = {name: preset_outcomes(name, progress) for name in ("randomized", "shifted")}
    lines = [
        "## P and lead on `competition` across the ensemble",
        "",
        "Issue 14, item 1: `competition` decided the calibration's headline (P loses the "
        "lap, the lead completes it). Across the robots the paper's data allow, it is "
        "this:",
        "",
        f"**P loses the lap on {np.mean(~p_lap):.0%} of plausible robots; the lead "
        f"completes it on {np.mean(l_lap):.0%}** ({n} members, one lap each from the "
        "start line, seed 0, no other effect).",
        "",
        "| | lead: lap | lead: lost |",
        "|---|---|---|",
        f"| P: lap | {np.sum(p_lap & l_lap)} | {np.sum(p_lap & ~l_lap)} |",
        f"| P: lost | {np.sum(~p_lap & l_lap)} | {np.sum(~p_lap & ~l_lap)} |",
        "",
        *_outcome_notes(rows),
        "![sensitivity](conditions/sensitivity.png)",
        "",
        "Per member: `conditions/ensemble_laps.csv`. Under the presets "
        f"({PRESET_EPISODES} seeds each, every effect drawn; the image disturbances they "
        "name are not yet applied by the env):",
        "",
        "| preset | P completes | lead completes |",
        "|---|---|---|",
    ]
    for name, rates in presets.items():
        lines.append(f"| {name} | {rates['P']:.0%} | {rates['lead']:.0%} |")
    lines += [
        "",
        "What this means for the benchmark: the P-loses/lead-completes outcome on "
        "`competition` is a property of the one calibrated point, not of what the paper's "
        "data determine. `competition` with the nominal robot is therefore the paper's "
        "experiment, a calibration track (protocol v2's tier e), not a held-out test "
        "track; the tests of generalisation are the ensemble (`randomized`) and the "
        "shifts beyond it (`shifted`).",
        "",
    ]
    return lines


def write_report(out_dir: str | Path = "results", progress: bool = True) -> Path:
    """Write ``conditions.md`` and ``conditions/*`` into ``out_dir``; returns the path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Conditions: robots drawn from what the paper allows",
        "",
        "Regenerate with `amr-gym conditions` (methods: `amr_gym/workflow/ensemble.py`, "
        "`amr_gym/plants/conditions.py`). Every number here comes from the paper's G_ol "
        "and the stated physical bounds; nothing was tuned on a track.",
        "",
    ]
    lines += ensemble_section()
    lines += preset_section()
    lines += outcomes_section(out, progress)
    path = out / "conditions.md"
    tmp = path.with_suffix(".md.tmp")
    with open(tmp, "w") as f:
        f.write("\n".join(lines) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path
