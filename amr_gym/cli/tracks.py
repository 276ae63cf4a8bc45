"""``python -m amr_gym.cli.tracks``: regenerate ``results/tracks/README.md`` and its figures
(``samples.png``, ``curvature.png``): each track family's distribution (length, max
|curvature|, direction changes, total turning) over ``--seeds`` seeds, its generation time,
and the P and lead controllers' completion of one lap on a few seeds per family.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from amr_gym.cli import _options

NAME = "tracks"
HELP = (
    "Sample every track family and write results/tracks/README.md: statistics over many "
    "seeds, sample and curvature figures, P and lead completion."
)

#: Statistics of :func:`amr_gym.world.roads.statistics` in the report, with their format.
_COLUMNS = (
    ("length_m", "length (m)", "{:.1f}"),
    ("max_abs_curvature", "max abs curvature (1/m)", "{:.2f}"),
    ("direction_changes", "direction changes / lap", "{:.0f}"),
    ("total_turning_deg", "total turning (deg)", "{:.0f}"),
    ("longest_straight_m", "longest straight (m)", "{:.1f}"),
    ("varying_share", "varying-radius share", "{:.2f}"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the track report."""
    _options.add_out(parser, "results/tracks", "report directory", checked=False)
    parser.add_argument(
        "--seeds", type=_positive, default=200, help="seeds per family (default: 200)"
    )
    parser.add_argument(
        "--samples", type=_positive, default=4, help="tracks per family in samples.png"
    )
    parser.add_argument(
        "--controller-seeds",
        type=_non_negative,
        default=10,
        help="seeds per family on which P and the lead drive a lap (default: 10; 0 skips)",
    )
    _options.add_no_progress(parser, bars=True)


def _positive(text: str) -> int:
    value = _non_negative(text)
    if value == 0:
        raise argparse.ArgumentTypeError("must be an integer >= 1")
    return value


def _non_negative(text: str) -> int:
    if not text.isascii() or not text.isdigit():
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return int(text)


def sample_families(seeds: int, progress: bool = True) -> dict[str, dict]:
    """Per family: the statistics of seeds ``0 .. seeds-1`` (arrays), the followed line's
    curvature samples (weighted by arc length), ms per track and the attempts used.
    """
    from tqdm import tqdm

    from amr_gym.world.families import family_draw
    from amr_gym.world.roads import statistics
    from amr_gym.world.tracks import FAMILIES

    out = {}
    for family in tqdm(FAMILIES, desc="families", disable=not progress):
        rows, kappas, weights, attempts, elapsed = [], [], [], [], 0.0
        for seed in range(seeds):
            start = time.perf_counter()
            track, _, attempt = family_draw(family, seed)
            elapsed += time.perf_counter() - start
            stats = statistics(track)
            stats["total_turning_deg"] = math.degrees(stats.pop("total_turning_rad"))
            rows.append(stats)
            kappas.append(track.reference.curvature)
            line = track.reference
            weights.append(line.seg_len if line.closed else np.append(line.seg_len, 0.0))
            attempts.append(attempt + 1)
        out[family] = {
            "stats": {k: np.array([r[k] for r in rows]) for k in rows[0]},
            "kappa": np.concatenate(kappas),
            "weight": np.concatenate(weights),
            "ms_per_track": 1e3 * elapsed / seeds,
            "attempts": np.array(attempts),
        }
    return out


def reference_ms(seeds: int) -> float:
    """ms per ``generated-<seed>`` track (today's generator), measured the same way."""
    from amr_gym.world.tracks import generate_track

    start = time.perf_counter()
    for seed in range(seeds):
        generate_track(seed)
    return 1e3 * (time.perf_counter() - start) / seeds


def drive(names: list[str], progress: bool = True) -> dict[str, dict[str, tuple[bool, float]]]:
    """Whether P and the lead complete one lap of each track (kinematic plant, defaults),
    and the largest |centroid - 160| px on the way.
    """
    import gymnasium as gym
    from tqdm import tqdm

    import amr_gym  # noqa: F401  (registers the env)
    from amr_gym.baselines import LeadCompensator, PController

    out: dict[str, dict[str, tuple[bool, float]]] = {}
    for name in tqdm(names, desc="laps", disable=not progress):
        out[name] = {}
        for label, controller in (("P", PController()), ("lead", LeadCompensator())):
            env = gym.make("AMRTrack-v0", track=name)
            obs, _ = env.reset(seed=0)
            controller.reset()
            done, peak = False, 0.0
            info: dict = {}
            while not done:
                obs, _, terminated, truncated, info = env.step(controller.act(obs))
                done = terminated or truncated
                peak = max(peak, abs(info["tracking_error_px"]))
            out[name][label] = (info["laps_completed"] >= 1, peak)
            env.close()
    return out


def plot_samples(path: Path, per_family: int = 4) -> None:
    """A grid: a row per family, ``per_family`` seeds each, lines as painted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from amr_gym.world.tracks import FAMILIES, make_track

    fig, axes = plt.subplots(
        len(FAMILIES),
        per_family,
        figsize=(3.0 * per_family, 2.6 * len(FAMILIES)),
        squeeze=False,
    )
    for row, family in zip(axes, FAMILIES, strict=True):
        for seed, ax in enumerate(row):
            track = make_track(f"{family}-{seed}")
            for line, style in ((track.left_line, "0.5"), (track.reference, "tab:red")):
                xy = np.vstack([line.xy, line.xy[:1]]) if line.closed else line.xy
                ax.plot(*xy.T, color=style, lw=0.8)
            ax.plot(*track.centre.xy.T, color="0.8", lw=0.5, ls=(0, (3, 3)))
            start = track.start_pose()
            tip = (start.x + 2.0 * math.cos(start.theta), start.y + 2.0 * math.sin(start.theta))
            ax.annotate("", xy=tip, xytext=(start.x, start.y), arrowprops={"arrowstyle": "-|>"})
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{track.name}: {track.length:.0f} m", fontsize=8)
    fig.suptitle("Track families (red: the followed line; arrow: the start, 2 m)")
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.98))
    _save(fig, path)


def plot_curvature(path: Path, sampled: dict[str, dict]) -> None:
    """Histograms of the followed line's signed curvature, weighted by arc length."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from amr_gym.world.roads import KAPPA_MAX, left_turn_limit

    fig, axes = plt.subplots(len(sampled), 1, figsize=(7, 1.4 * len(sampled)), sharex=True)
    bins = np.linspace(-0.8, 0.8, 81)
    for ax, (family, data) in zip(axes, sampled.items(), strict=True):
        bent = np.abs(data["kappa"]) > 1e-9
        ax.hist(data["kappa"][bent], bins=bins, weights=data["weight"][bent], color="tab:blue")
        for x in (-KAPPA_MAX, left_turn_limit()):
            ax.axvline(x, color="tab:red", lw=0.8)
        ax.set_yticks([])
        ax.set_ylabel(family, rotation=0, ha="right", va="center")
    axes[-1].set_xlabel("curvature of the followed line, 1/m (positive: left); straights left out")
    fig.suptitle("Curvature over each family's seeds (red: the bounds)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    _atomic(path, lambda f: fig.savefig(f, format="png", dpi=110))
    plt.close(fig)


def _atomic(path: Path, write) -> None:
    """Write ``path`` all or nothing: a temp file in the same directory, fsync, rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp's 0600 is for the temp file, not the result
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def report(sampled: dict[str, dict], ref_ms: float, laps: dict[str, dict]) -> str:
    """The Markdown of ``README.md``."""
    from amr_gym.world import roads

    seeds = len(next(iter(sampled.values()))["attempts"])
    lines = [
        "# Track families",
        "",
        "Regenerate: `amr-gym tracks` (or `python -m amr_gym.cli.tracks`). Generators:",
        "`amr_gym/world/families.py`, building blocks and validity rules:",
        "`amr_gym/world/roads.py` (their docstrings give each family's draws and the",
        "reasons for the bounds). Every `<family>-<seed>` is a `track=` value.",
        "",
        "## Bounds every track meets",
        "",
        f"- |curvature| of the followed (right-hand) line <= {roads.KAPPA_MAX} 1/m. The",
        "  camera alone would allow 1.67 1/m (the line leaves the far edge of the footprint,",
        "  0.473 m ahead and 0.256 m to the side, on a 0.60 m radius); holding a curve takes",
        "  `curvature_voltage` = 0.308 V per 1/m (0.23 V at the bound, 7 % of the 3.5 V",
        "  range), which at the paper's DC loop gain K_P = 0.0015 V/px (P and lead alike)",
        "  puts the centroid 205 px per 1/m off centre: the image edge (160 px) at 0.78 1/m.",
        "  The bound sits just inside that.",
        f"- left turns (followed line outside) <= {roads.left_turn_limit():.2f} 1/m: the",
        f"  inner limit line keeps a radius >= {roads.INNER_RADIUS_MIN} m.",
        f"- loops close within {roads.CLOSURE_TOL_M:g} m and {roads.CLOSURE_TOL_RAD:g} rad;",
        f"  non-neighbouring parts of a road keep {roads.CLEARANCE_M} m of floor between",
        "  their outer lines, except at a figure-8's crossing; markings as on every track",
        "  (both limit lines, centre dashes; a zebra on `pro`).",
        "- a draw that breaks a rule is replaced by the next sub-seed `[seed, attempt, key]`.",
        "",
        f"## Distributions over seeds 0-{seeds - 1} (median [5th, 95th percentile])",
        "",
        "| family | " + " | ".join(c[1] for c in _COLUMNS) + " | ms / track | draws |",
        "|---" * (len(_COLUMNS) + 3) + "|",
    ]
    for family, data in sampled.items():
        cells = []
        for key, _, fmt in _COLUMNS:
            lo, mid, hi = np.percentile(data["stats"][key], [5, 50, 95])
            cells.append(f"{fmt.format(mid)} [{fmt.format(lo)}, {fmt.format(hi)}]")
        draws = f"{np.mean(data['attempts']):.2f} (max {np.max(data['attempts'])})"
        lines.append(
            f"| `{family}` | " + " | ".join(cells) + f" | {data['ms_per_track']:.1f} | {draws} |"
        )
    lines += [
        "",
        "ms / track: generation alone, this run, on a shared machine; `generated-<seed>`",
        f"took {ref_ms:.1f} ms in the same run. Draws: attempts per seed (mean, max).",
        "Direction changes: sign changes of the curvature round the lap, straights",
        f"(|curvature| < {roads.STRAIGHT_KAPPA} 1/m) skipped. Varying-radius share: the",
        "share of the lap where the curvature takes three or more values within 0.5 m.",
        "",
        "![samples](samples.png)",
        "",
        "![curvature](curvature.png)",
        "",
    ]
    if laps:
        lines += [
            "## P and lead, one lap (kinematic plant, default env)",
            "",
            "A sanity check, not a benchmark: seeds 0 .. n-1 of each family, "
            '`gym.make("AMRTrack-v0", track=name)`, `reset(seed=0)`.',
            "",
            "Peak error: the largest |centroid - 160| of each episode (median over the",
            "seeds); the line is lost near 160 px.",
            "",
            "| family | P completes | lead completes | P peak error (px) | lead peak error (px) |",
            "|---|---|---|---|---|",
        ]
        for family in sampled:
            rows = [v for k, v in laps.items() if k.rsplit("-", 1)[0] == family]
            cells = [f"{sum(r[c][0] for r in rows)} / {len(rows)}" for c in ("P", "lead")]
            cells += [f"{np.median([r[c][1] for r in rows]):.0f}" for c in ("P", "lead")]
            lines.append(f"| `{family}` | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Write the report and print its path."""
    from amr_gym.world.tracks import FAMILIES

    sampled = sample_families(args.seeds, progress=not args.no_progress)
    ref_ms = reference_ms(min(args.seeds, 50))
    names = [f"{f}-{s}" for f in FAMILIES for s in range(args.controller_seeds)]
    laps = drive(names, progress=not args.no_progress) if names else {}
    plot_samples(args.out / "samples.png", args.samples)
    plot_curvature(args.out / "curvature.png", sampled)
    text = report(sampled, ref_ms, laps)
    path = args.out / "README.md"
    _atomic(path, lambda f: f.write(text.encode()))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(_options.standalone(sys.modules[__name__]))
