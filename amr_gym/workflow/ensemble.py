"""The calibration ensemble: every physically plausible robot whose linearisation fits the
paper's ``G_ol(jw)`` within the stated band.

:mod:`amr_gym.workflow.calibration` pins one robot: it fixes the wheel base, dead-zone,
latency and camera mount at estimates and solves the speed and tilt. The paper's data do
not determine those estimates (issue 11): the fit constrains three numbers of the
linearisation ``K (a s + 1) / (s^2 (tau s + 1)) exp(-s n Ts)``, not the eight physical
parameters behind them. The ensemble keeps every combination the data allow.

Method. The free parameters (:data:`BOUNDS`, each with its reason) are drawn by a
scrambled Sobol sequence (:data:`SEED`, ``2**M_LOG2`` points): wheel base, dead-zone,
motor lag, latency, camera height, mount and focal length. For each draw, with its lag
and latency fixed:

1. the gain ``K`` and look-ahead time ``a`` that best fit ``G_ol`` in the crossover band
   (the acceptance band of :mod:`~amr_gym.workflow.calibration`: within a factor 2 of the
   lead loop's crossover) are found by minimising the worst error there, each error
   relative to its tolerance (:data:`~amr_gym.workflow.calibration.STATED_MAX_DB`,
   :data:`~amr_gym.workflow.calibration.STATED_MAX_DEG`);
2. the nominal speed and camera tilt that give that ``K`` and ``a`` are solved with
   :func:`~amr_gym.workflow.calibration.solve_speed_and_tilt`, as the calibration does;
   ``metres_per_pixel = 1 / c_e`` follows;
3. the draw is accepted when the robot's linearisation (recomputed from the camera by
   :func:`~amr_gym.workflow.calibration.quality`) is within 2 dB and 5 degrees of
   ``G_ol`` over the crossover band, and the solved speed and tilt are plausible
   (:data:`SPEED_RANGE`, :data:`MAX_AXIS_DISTANCE_M`).

The accepted members are stored in ``amr_gym/plants/data/ensemble.json`` (the env cannot
import this layer), with the generation command and code version; the loader is
:mod:`amr_gym.plants.ensemble`. Regenerate with ``python -m amr_gym.workflow.ensemble``.

This module imports no gymnasium.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares, minimize
from scipy.stats import qmc
from tqdm import tqdm

import amr_gym
from amr_gym import paper
from amr_gym.plants.base import RobotParameters
from amr_gym.plants.ensemble import ENSEMBLE_PATH
from amr_gym.workflow import calibration as cal
from amr_gym.world.camera import CameraParameters


@dataclass(frozen=True)
class Bound:
    """Uniform range of one free parameter, with where it comes from."""

    low: float
    high: float
    reason: str


def _focal(hfov_deg: float) -> float:
    return 0.5 * paper.IMAGE_WIDTH_PX / math.tan(math.radians(0.5 * hfov_deg))


#: The free parameters and their bounds. Latency is drawn as a real number and floored
#: to whole frames.
BOUNDS: dict[str, Bound] = {
    "wheel_base": Bound(
        0.30,
        0.55,
        "Fig. 1: a 2007 laptop (0.33-0.36 m wide) carried between the wheels; from wheels "
        "just under its edges (0.30 m) to wheels outside two screwdriver drives beside it "
        "(0.36 + 2 x 0.095 m)",
    ),
    "dead_zone": Bound(
        0.05,
        1.30,
        "static friction of a geared cordless-screwdriver motor, from a free-running "
        "gearbox to 1.3 V; Sec. III-A runs the motors outside their dead-zones at "
        "V_nominal = 1.5 V, so it stays at least 0.2 V below",
    ),
    "motor_time_constant": Bound(
        0.01,
        0.30,
        "a small geared DC motor's electromechanical lag (tens of ms) up to a few hundred "
        "ms with a ~3 kg laptop robot's inertia reflected through the gearbox",
    ),
    "latency_frames": Bound(
        0.0,
        4.0,
        "0-3 whole frames (0-150 ms): a USB webcam's exposure and transfer plus Simulink "
        "processing under Windows XP, each at most a period",
    ),
    "height": Bound(
        0.25,
        0.50,
        "webcam on the laptop's lid: a 2007 laptop's open lid (0.22-0.27 m) on a chassis "
        "of 0.03-0.23 m",
    ),
    "mount_x": Bound(
        -0.15,
        0.20,
        "lens from behind the axle (the lid's hinge at the back) to ahead of it",
    ),
    "focal_px": Bound(
        _focal(65.0),
        _focal(40.0),
        "a webcam's horizontal field of view of 40-65 degrees at 320 x 240",
    ),
}
#: Plausible nominal speeds, m/s: a laptop robot on screwdriver motors at 30 % voltage, up
#: to a competition pace.
SPEED_RANGE: tuple[float, float] = (0.2, 2.0)
#: Farthest the optical axis may meet the floor ahead of the axle, metres (a line follower
#: looks at the floor just ahead).
MAX_AXIS_DISTANCE_M = 1.5
#: Seed and size (log2) of the Sobol sequence.
SEED = 11
M_LOG2 = 10
#: Names of the free parameters, in the Sobol dimensions' order.
FREE: tuple[str, ...] = tuple(BOUNDS)


def draws(m_log2: int = M_LOG2, seed: int = SEED) -> np.ndarray:
    """The scrambled Sobol points scaled to :data:`BOUNDS`, shape ``(2**m_log2, 7)``."""
    unit = qmc.Sobol(d=len(BOUNDS), scramble=True, seed=seed).random_base2(m_log2)
    low = np.array([b.low for b in BOUNDS.values()])
    high = np.array([b.high for b in BOUNDS.values()])
    return qmc.scale(unit, low, high)


def fit_gain_and_lookahead(latency_frames: int, tau: float) -> cal.StructuralFit:
    """``K`` and ``a`` of the linearisation that minimise its worst error against
    ``G_ol`` in the crossover band, relative to the stated tolerances (module doc).
    """
    w = cal.frequencies()
    s = 1j * w
    lo, hi = cal.crossover_band()
    near = (w >= lo) & (w <= hi)
    target = cal.response(cal.identified_tf(), w)
    delay = np.exp(-s * latency_frames * paper.TS)

    def model(p: np.ndarray) -> np.ndarray:
        k, a = np.exp(p)
        return k * (a * s + 1) / (s * s * (tau * s + 1)) * delay

    def scaled(p: np.ndarray) -> np.ndarray:
        ratio = model(p)[near] / target[near]
        return np.concatenate(
            [
                20 * np.log10(np.abs(ratio)) / cal.STATED_MAX_DB,
                np.degrees(np.angle(ratio)) / cal.STATED_MAX_DEG,
            ]
        )

    start = least_squares(scaled, np.log([3000.0, 0.3])).x
    best = minimize(
        lambda p: float(np.max(np.abs(scaled(p)))),
        start,
        method="Nelder-Mead",
        options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 4000},
    )
    k, a = (float(x) for x in np.exp(best.x))
    quality = cal.fit_quality(model(best.x), w)
    return cal.StructuralFit(latency_frames, k, a, tau, quality, float(best.fun))


def solve_member(values: np.ndarray) -> dict | None:
    """The robot of one draw (values in :data:`FREE` order), or None when it is rejected.

    Returns:
        ``{"robot": {...}, "camera": {...}, "fit": {...}}`` of plain floats.
    """
    drawn = dict(zip(FREE, (float(x) for x in values), strict=True))
    latency = min(int(math.floor(drawn["latency_frames"])), 3)
    fit = fit_gain_and_lookahead(latency, drawn["motor_time_constant"])
    if fit.quality.crossover_db > cal.STATED_MAX_DB or (
        fit.quality.crossover_deg > cal.STATED_MAX_DEG
    ):
        return None
    robot = RobotParameters(
        wheel_base=drawn["wheel_base"],
        dead_zone=drawn["dead_zone"],
        motor_time_constant=drawn["motor_time_constant"],
        latency_frames=latency,
    )
    try:  # the tilt is solved below; the start only has to be a camera that can exist
        camera = replace(
            CameraParameters(),
            height=drawn["height"],
            mount_x=drawn["mount_x"],
            focal_px=drawn["focal_px"],
        )
        speed, camera = cal.solve_speed_and_tilt(fit, robot, camera)
    except ValueError:
        return None
    if not (SPEED_RANGE[0] <= speed <= SPEED_RANGE[1]):
        return None
    if camera.axis_distance > MAX_AXIS_DISTANCE_M:
        return None
    c_e, _ = cal.camera_sensitivities(camera)
    robot = replace(robot, nominal_speed=speed, metres_per_pixel=1.0 / c_e)
    q = cal.quality(robot, camera)
    if q.crossover_db > cal.STATED_MAX_DB or q.crossover_deg > cal.STATED_MAX_DEG:
        return None
    return {
        "robot": asdict(robot),
        "camera": asdict(camera),
        "fit": {
            "gain": fit.gain,
            "lookahead_time": fit.lookahead_time,
            "crossover_db": q.crossover_db,
            "crossover_deg": q.crossover_deg,
        },
    }


def _code_version() -> str:
    try:
        out = subprocess.run(
            ["git", "-C", str(Path(__file__).parent), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        )
        return f"amr-gym {amr_gym.__version__}, git {out.stdout.strip()}"
    except (OSError, subprocess.CalledProcessError):
        return f"amr-gym {amr_gym.__version__}"


def generate(m_log2: int = M_LOG2, seed: int = SEED, progress: bool = True) -> dict:
    """Draw, solve and keep the accepted members (module doc); the file's content."""
    points = draws(m_log2, seed)
    members = []
    for index, values in enumerate(tqdm(points, desc="ensemble", disable=not progress)):
        member = solve_member(values)
        if member is not None:
            members.append({"draw": index, "values": [float(x) for x in values], **member})
    return {
        "description": "Robots whose linearisation fits G_ol within "
        f"{cal.STATED_MAX_DB} dB / {cal.STATED_MAX_DEG} deg over the crossover band "
        "(amr_gym.workflow.ensemble)",
        "command": "python -m amr_gym.workflow.ensemble",
        "code_version": _code_version(),
        "sobol": {"seed": seed, "m_log2": m_log2, "draws": len(points)},
        "free": list(FREE),
        "bounds": {name: [b.low, b.high, b.reason] for name, b in BOUNDS.items()},
        "speed_range": list(SPEED_RANGE),
        "max_axis_distance_m": MAX_AXIS_DISTANCE_M,
        "members": members,
    }


def write(data: dict, path: Path = ENSEMBLE_PATH) -> Path:
    """Write ``data`` as JSON all or nothing (temp file, fsync, replace)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        head = {k: v for k, v in data.items() if k != "members"}
        text = json.dumps(head, indent=1)[:-2] + ',\n "members": [\n'
        text += ",\n".join("  " + json.dumps(m) for m in data["members"]) + "\n ]\n}\n"
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m amr_gym.workflow.ensemble [--m-log2 M] [--out PATH]``."""
    parser = argparse.ArgumentParser(description="Regenerate the calibration ensemble.")
    parser.add_argument("--m-log2", type=int, default=M_LOG2, help="log2 of the Sobol draws")
    parser.add_argument("--out", type=Path, default=ENSEMBLE_PATH, help="the JSON file")
    args = parser.parse_args(argv)
    data = generate(args.m_log2)
    path = write(data, args.out)
    print(f"wrote {path}: {len(data['members'])} of {data['sobol']['draws']} draws accepted")
    return 0


if __name__ == "__main__":
    sys.exit(main())
