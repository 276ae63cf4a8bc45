r"""Ship the issue-22 runs and measure the issue's shift table.

Usage::

    python -m amr_gym.train.dr_report ship --runs /tmp/runs/hist_s0 /tmp/runs/hist_s1 \\
        --name ppo_hist
    python -m amr_gym.train.dr_report shifts --entries PID LQG-delay PPO-hist \\
        --out results/learned/shifts

``ship``: of the given runs (seeds of one config), the one whose selected checkpoint has
the lowest validation lap-equivalent error is copied to
``amr_gym/baselines/weights/<name>.zip`` without its optimiser state (it must load without
unpickling); every run's ``config.json``, ``eval.csv``, ``curve.png`` and
``summary.json`` go to ``results/learned/<name>/seed<k>/``, and ``seeds.json`` records
the choice. Selection uses validation scores only.

``curves --group LABEL=DIR[,DIR] ... --reference NAME=PX --out F.png``: validation
curves of groups of runs (:func:`curves`).

``oscillation --entry LABEL=SPEC ... --world NAME ... --out F.png``: how each entry's
loop rings on one validation track (:func:`oscillation`; the table beside it as
``F.md``).

``shifts``: the issue's table (total latency 4 and 5, motor lag x3, speed x1.3, lag x2
with latency 4, and the nominal robot) on **test** tracks of protocol v3's tier (a)
(the first 4 per training family, seeds 4000-4003: 20 tracks; no entry trained or was
selected on them),
reset seed 0, v1's noise, ``AMRTrack-v1``, batched. Cells: laps completed % / median RMS
error (px) over the episodes; ``shifts.csv`` holds every episode.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym.plants.conditions import Conditions
from amr_gym.train import dr
from amr_gym.utils import atomic

ROOT = Path(__file__).resolve().parents[2]
WEIGHTS = ROOT / "amr_gym" / "baselines" / "weights"
RESULTS = ROOT / "results" / "learned"

#: The issue's shifts of the nominal robot (latency: total frames; the robot has 2).
#: (The validation worlds of the same names, :data:`amr_gym.train.dr.VALIDATION_WORLDS`.)
SHIFTS: dict[str, Conditions] = {
    label: dr.VALIDATION_WORLDS[name]
    for label, name in (
        ("nominal (latency 2)", "nominal"),
        ("total latency 4", "latency 4"),
        ("total latency 5", "latency 5"),
        ("motor lag x3", "lag x3"),
        ("speed x1.3", "speed x1.3"),
        ("lag x2 + latency 4", "lag x2 + latency 4"),
    )
}


def selected_score(run_dir: Path) -> float:
    """The validation lap-equivalent error of a run's selected checkpoint."""
    summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    return float(summary["selected"]["lap_equivalent_px"])


def ship(runs: list[Path], name: str) -> dict[str, Any]:
    """Ship the best of ``runs`` (module doc); returns ``seeds.json``'s content."""
    from amr_gym.train.learned import ship as ship_zip

    scores = {str(r): selected_score(r) for r in runs}
    best = min(runs, key=lambda r: scores[str(r)])
    out = RESULTS / name
    for run in runs:
        seed = json.loads((run / "config.json").read_text(encoding="utf-8"))["seed"]
        for item in ("config.json", "eval.csv", "curve.png", "summary.json"):
            atomic.copy_file(run / item, out / f"seed{seed}" / item)
    ship_zip(best / "best_model.zip", WEIGHTS / f"{name}.zip")
    record = {
        "shipped": json.loads((best / "config.json").read_text(encoding="utf-8"))["seed"],
        "rule": "lowest validation lap-equivalent error of the selected checkpoint",
        "validation_lap_equivalent_px": {
            str(json.loads((Path(r) / "config.json").read_text(encoding="utf-8"))["seed"]): s
            for r, s in scores.items()
        },
    }
    atomic.write_text(out / "seeds.json", json.dumps(record, indent=2) + "\n")
    return record


#: Test tracks per training family of the shift table.
SHIFT_TRACKS_PER_FAMILY = 4


def shift_tracks() -> list[str]:
    """The first :data:`SHIFT_TRACKS_PER_FAMILY` test tracks of each training family of
    protocol v3's tier (a) (track seeds from 4000).
    """
    from amr_gym.bench.protocol_v2 import V2_TRAIN_FAMILIES
    from amr_gym.bench.protocol_v3_data import V3_TEST_SEED_BASE

    seeds = range(V3_TEST_SEED_BASE, V3_TEST_SEED_BASE + SHIFT_TRACKS_PER_FAMILY)
    return [f"{f}-{s}" for f in V2_TRAIN_FAMILIES for s in seeds]


def shift_rows(spec: str, tracks: list[str]) -> list[dict[str, Any]]:
    """Every episode of entry ``spec`` under every shift (batched, one vector env)."""
    from amr_gym.baselines.loader import load_entry
    from amr_gym.bench.batched import run_batched

    entry = load_entry(spec)
    names = list(SHIFTS)
    episodes = [(t, 0) for _ in names for t in tracks]
    conds = [SHIFTS[s] for s in names for _ in tracks]
    eps = run_batched(
        entry.controller,
        episodes,
        name=entry.name,
        env_kwargs={"measurement_noise_px": 1.0, "start_offset_px": 10.0, "conditions": conds},
        env_id="AMRTrack-v1",
    )
    rows = []
    for i, ep in enumerate(eps):
        row = {k: ep.row[k] for k in ("policy", "track", "seed", "completed", "completion")}
        row["rms_error_px"] = ep.row["rms_error_px"]
        row["shift"] = names[i // len(tracks)]
        rows.append(row)
    return rows


def shift_table(rows: list[dict[str, Any]]) -> str:
    """Markdown: laps % / median RMS (px) per entry and shift."""
    entries = list(dict.fromkeys(r["policy"] for r in rows))
    lines = [
        "| shift | " + " | ".join(entries) + " |",
        "|---" * (len(entries) + 1) + "|",
    ]
    for shift in SHIFTS:
        cells = []
        for e in entries:
            sel = [r for r in rows if r["policy"] == e and r["shift"] == shift]
            laps = 100 * np.mean([float(r["completed"]) for r in sel])
            rms = np.median([r["rms_error_px"] for r in sel])
            cells.append(f"{laps:.0f} / {rms:.1f}")
        lines.append(f"| {shift} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def shifts(entries: list[str], out: Path) -> str:
    """Run the shift table for ``entries``; writes ``shifts.csv`` and ``shifts.md``."""
    from tqdm.auto import tqdm

    tracks = shift_tracks()
    rows: list[dict[str, Any]] = []
    for spec in tqdm(entries, desc="shift table", unit="entry"):
        rows += shift_rows(spec, tracks)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic.write_text(out / "shifts.csv", buf.getvalue())
    table = shift_table(rows)
    atomic.write_text(out / "shifts.md", table)
    return table


def validation_interval(
    spec: str, tracks: int = 10, reps: int = 2000, seed: int = 0
) -> dict[str, Any]:
    """Entry ``spec`` on the validation worlds of :mod:`amr_gym.train.dr` (``tracks``
    validation tracks x every world, batched): the mean lap-equivalent error and its 95 %
    bootstrap interval over the episodes, and the laps completed.
    """
    from amr_gym.baselines.loader import load_entry
    from amr_gym.bench.batched import run_batched
    from amr_gym.bench.stats import lap_equivalent_error

    names = list(dr.VALIDATION_WORLDS)
    val = dr.validation_tracks(tracks)
    episodes = [(t, 0) for _ in names for t in val]
    conds = [dr.VALIDATION_WORLDS[w] for w in names for _ in val]
    entry = load_entry(spec)
    rows = [
        ep.row
        for ep in run_batched(
            entry.controller,
            episodes,
            name=entry.name,
            env_kwargs={**dr.VALIDATION_BASE, "conditions": conds},
            env_id=dr.ENV_ID,
        )
    ]
    e = lap_equivalent_error(
        np.array([r["rms_error_px"] for r in rows]),
        np.array([min(float(r["completion"]), 1.0) for r in rows]),
    )
    rng = np.random.default_rng(seed)
    means = e[rng.integers(len(e), size=(reps, len(e)))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return {
        "entry": entry.name,
        "lap_equivalent_px": float(e.mean()),
        "low": float(low),
        "high": float(high),
        "laps_pct": 100 * float(np.mean([float(r["completed"]) for r in rows])),
        "episodes": len(rows),
    }


def curves(groups: dict[str, list[Path]], out: Path, references: dict[str, float]) -> Path:
    """One PNG: validation lap-equivalent error against env-steps for every run of every
    group (one colour per group), with the classical entries' validation scores as lines.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i, (label, runs) in enumerate(groups.items()):
        for j, run in enumerate(runs):
            with (run / "eval.csv").open(encoding="utf-8") as fh:
                rows = list(csv.DictReader(fh))
            t = [float(r["timesteps"]) for r in rows]
            e = [float(r["lap_equivalent_px"]) for r in rows]
            ax.plot(t, e, "o-", ms=3, color=f"C{i}", alpha=0.8, label=label if j == 0 else None)
    for k, (name, value) in enumerate(references.items()):
        ax.axhline(value, ls="--", color=f"C{len(groups) + k}", label=f"{name} (validation)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("validation lap-equivalent error, px")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("Validation worlds of amr_gym.train.dr (v3 validation split)")
    fig.tight_layout()
    atomic.save_figure(out, fig, dpi=90)
    plt.close(fig)
    return out


#: Seconds of each episode :func:`oscillation` draws.
TRACE_S = 12.0


def oscillation(
    specs: dict[str, str], worlds: list[str], out: Path, track: str | None = None
) -> str:
    """How each entry's loop rings on one validation track under some validation worlds
    (:data:`~amr_gym.train.dr.VALIDATION_WORLDS`, reset seed 0, batched): a PNG of the
    tracking error over the first :data:`TRACE_S` seconds (one panel per world) and a
    Markdown table per (entry, world) of the RMS error, the sign changes of the error per
    second, the RMS dV and the share of steps at the entry's largest |dV|.

    Args:
        specs: label -> entry spec (a built-in name or a model zip).
        worlds: names of validation worlds.
        out: the PNG; the table goes beside it as ``<stem>.md``.
        track: a validation track (default: the first of :func:`dr.validation_tracks`).

    Raises:
        ValueError: an unknown world.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from amr_gym import paper
    from amr_gym.baselines.loader import load_entry
    from amr_gym.bench.batched import run_batched

    unknown = [w for w in worlds if w not in dr.VALIDATION_WORLDS]
    if unknown or not worlds:
        known = ", ".join(dr.VALIDATION_WORLDS)
        raise ValueError(f"unknown or no validation world(s) {unknown}; known: {known}")
    track = track or dr.validation_tracks(10)[0]
    fig, axes = plt.subplots(len(worlds), 1, figsize=(8, 2.6 * len(worlds)), squeeze=False)
    lines = [
        f"Validation track `{track}`, reset seed 0, `AMRTrack-v1` (`dr.VALIDATION_BASE`).",
        "",
        "| entry | world | RMS error, px | sign changes of the error per s | RMS dV, V "
        "| steps at the largest abs(dV), % |",
        "|---|---|---|---|---|---|",
    ]
    for i, (label, spec) in enumerate(specs.items()):
        entry = load_entry(spec)
        conds = [dr.VALIDATION_WORLDS[w] for w in worlds]
        eps = run_batched(
            entry.controller,
            [(track, 0)] * len(worlds),
            name=label,
            env_kwargs={**dr.VALIDATION_BASE, "conditions": conds},
            env_id="AMRTrack-v1",
        )
        for ax, world, ep in zip(axes[:, 0], worlds, eps, strict=True):
            err = np.asarray(ep.centroid_px[1:], dtype=float) - paper.REFERENCE_PX
            dv = np.abs(np.asarray(ep.dv, dtype=float))
            changes = np.count_nonzero(np.diff(np.sign(err)) != 0) / (len(err) * paper.TS)
            at_max = 100.0 * np.mean(dv >= dv.max() - 1e-9) if len(dv) else math.nan
            lines.append(
                f"| {label} | {world} | {ep.row['rms_error_px']:.1f} | {changes:.2f} | "
                f"{np.sqrt(np.mean(dv**2)):.3f} | {at_max:.0f} |"
            )
            k = int(TRACE_S / paper.TS)
            t = np.arange(len(err[:k])) * paper.TS
            ax.plot(t, err[:k], color=f"C{i}", lw=1, label=label)
            ax.set_title(world, fontsize=9)
            ax.set_ylabel("error, px")
    axes[-1, 0].set_xlabel("time, s")
    axes[0, 0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    atomic.save_figure(out, fig, dpi=90)
    plt.close(fig)
    table = "\n".join(lines) + "\n"
    atomic.write_text(out.with_suffix(".md"), table)
    return table


def _reference(text: str) -> tuple[str, float]:
    """``"NAME=PX"`` as ``(name, px)``; raises ValueError naming the bad text."""
    name, _, value = text.rpartition("=")
    try:
        px = float(value)
    except ValueError:
        px = math.nan
    if not name or not math.isfinite(px):
        raise ValueError(f"a reference is NAME=PX (a finite number), got {text!r}")
    return name, px


def main(argv: list[str] | None = None) -> int:
    """Command line of ``python -m amr_gym.train.dr_report``."""
    parser = argparse.ArgumentParser(prog="python -m amr_gym.train.dr_report")
    sub = parser.add_subparsers(dest="command", required=True)
    p_ship = sub.add_parser("ship", help="ship the best seed of some runs")
    p_ship.add_argument("--runs", nargs="+", required=True, type=Path)
    p_ship.add_argument("--name", required=True)
    p_shift = sub.add_parser("shifts", help="the issue's shift table on test tracks")
    p_shift.add_argument("--entries", nargs="+", required=True)
    p_shift.add_argument("--out", type=Path, default=RESULTS)
    p_curves = sub.add_parser("curves", help="validation curves of groups of runs, one PNG")
    p_curves.add_argument("--group", action="append", required=True, metavar="LABEL=DIR,...")
    p_curves.add_argument("--reference", action="append", default=[], metavar="NAME=PX")
    p_curves.add_argument("--out", type=Path, required=True)
    p_osc = sub.add_parser("oscillation", help="error traces and ringing on one track")
    p_osc.add_argument("--entry", action="append", required=True, metavar="LABEL=SPEC")
    p_osc.add_argument("--world", action="append", required=True)
    p_osc.add_argument("--track", default=None)
    p_osc.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    if args.command == "oscillation":
        specs = {}
        for item in args.entry:
            label, sep, spec = item.partition("=")
            if not sep or not label or not spec:
                parser.error(f"an entry is LABEL=SPEC, got {item!r}")
            specs[label] = spec
        try:
            print(oscillation(specs, args.world, args.out, args.track))
        except ValueError as exc:
            parser.error(str(exc))
        return 0
    if args.command == "curves":
        from amr_gym.train.ablations import parse_variant

        try:
            groups = dict(parse_variant(g) for g in args.group)
            refs = dict(_reference(r) for r in args.reference)
        except ValueError as exc:
            parser.error(str(exc))
        print(curves(groups, args.out, refs))
    elif args.command == "ship":
        print(json.dumps(ship(args.runs, args.name), indent=2))
    else:
        print(shifts(args.entries, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
