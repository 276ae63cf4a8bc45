"""The learned entries against the shipped PPO and the classical ones, on the validation
tracks only, under the training distribution (``conditions="randomized"``).

Usage::

    python -m amr_gym.train.learned_report --out results/learned

Every entry runs the same episodes: the protocol-v1 ``VALIDATION_TRACKS`` (never a test
track) times ``--seeds`` (default 100..104, not the seed 0 the trainings selected on), one
lap, the protocol's noise and start offset, ``conditions="randomized"`` with the raster
centroid (the image disturbances need it); an entry with ``obs_mode = "image"`` gets the
camera image. Writes ``validation.csv`` (one row per episode) and ``validation.md`` (mean
per entry, with a 95 % bootstrap CI over the episodes: there are only four validation
tracks, so treat these as a development check, not as the benchmark's result).
"""

from __future__ import annotations

import argparse
import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym.baselines.loader import load_entry
from amr_gym.bench import protocol
from amr_gym.utils import atomic

#: Entries compared by default.
ENTRIES = ("lead", "PID", "PPO", "PPO-DR", "PPO-CNN", "RPPO")
#: The conditions of the comparison (the training distribution of the learned entries).
CONDITIONS: dict[str, Any] = {
    **protocol.CONDITIONS,
    "conditions": "randomized",
    "centroid_method": "raster",
    "laps": 1,
}


def episodes(name: str, seeds: list[int]) -> list[dict[str, Any]]:
    """One row per validation episode of the entry ``name``."""
    from amr_gym.bench.evaluation import evaluate

    controller = load_entry(name).controller
    kwargs = dict(CONDITIONS, plant=protocol.default_plant())
    if getattr(controller, "obs_mode", "centroid") == "image":
        kwargs["obs_mode"] = "image"
    rows = evaluate(
        controller,
        tracks=list(protocol.VALIDATION_TRACKS),
        seeds=seeds,
        name=name,
        env_kwargs=kwargs,
        progress=True,
    )
    keep = ("policy", "track", "seed", "completed", "rms_error_px", "rms_dv", "return")
    return [{k: r[k] for k in keep if k in r} | {"policy": name} for r in rows]


def _ci(values: np.ndarray, rng: np.random.Generator) -> tuple[float, float]:
    means = rng.choice(values, size=(2000, values.size)).mean(axis=1)
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown: laps completed and RMS error per entry, with bootstrap CIs."""
    rng = np.random.default_rng(0)
    lines = [
        "| entry | episodes | laps completed, % [95 % CI] | RMS error, px [95 % CI] | RMS dV, V |",
        "|---|---|---|---|---|",
    ]
    for name in dict.fromkeys(r["policy"] for r in rows):
        mine = [r for r in rows if r["policy"] == name]
        done = np.array([float(r["completed"]) for r in mine])
        err = np.array([float(r["rms_error_px"]) for r in mine])
        dv = np.mean([float(r["rms_dv"]) for r in mine])
        lo, hi = _ci(done, rng)
        elo, ehi = _ci(err, rng)
        lines.append(
            f"| {name} | {len(mine)} | {100 * done.mean():.0f} [{100 * lo:.0f}, {100 * hi:.0f}]"
            f" | {err.mean():.2f} [{elo:.2f}, {ehi:.2f}] | {dv:.3f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command line of ``python -m amr_gym.train.learned_report``."""
    parser = argparse.ArgumentParser(
        prog="python -m amr_gym.train.learned_report", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--out", default="results/learned", help="output directory")
    parser.add_argument("--entries", nargs="+", default=list(ENTRIES))
    parser.add_argument("--seeds", nargs="+", type=int, default=list(range(100, 105)))
    args = parser.parse_args(argv)
    rows: list[dict[str, Any]] = []
    for name in args.entries:
        rows += episodes(name, args.seeds)
    out = Path(args.out)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic.write_text(out / "validation.csv", buf.getvalue())
    text = (
        f"Validation tracks {', '.join(protocol.VALIDATION_TRACKS)}, seeds "
        f"{', '.join(map(str, args.seeds))}, conditions {CONDITIONS}.\n\n" + table(rows)
    )
    atomic.write_text(out / "validation.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
