r"""The issue-22 ablations with intervals over validation tasks x training seeds.

Usage::

    python -m amr_gym.train.ablations --variant "PPO-hist (1M)=/tmp/runs/hist_s0,..." \
        --variant "k = 1 (150k)=/tmp/runs/abl_k1" --reference LQG-delay --reference PID \
        --out results/learned/ablations

A *variant* is a label and the run directories of its training seeds (each holding
``config.json`` and a model zip from :mod:`amr_gym.train.dr`); a *reference* is a
built-in entry (one run). Every model drives the validation worlds of
:mod:`amr_gym.train.dr` (:data:`~amr_gym.train.dr.VALIDATION_WORLDS` on 10 tracks of v3's
validation split, reset seed 0, batched): a *task* is a (world, track) pair, 70 of them;
a variant's matrix is ``(seeds, tasks)`` of lap-equivalent error
(:func:`amr_gym.bench.stats.lap_equivalent_error`). Never a test track or seed.

Intervals are rliable's stratified bootstrap over tasks and the seeds of each task
(:func:`amr_gym.bench.stats.interval_estimates`, 95 %): the mean lap-equivalent error
(px) and the probability that the variant improves on the first reference
(:func:`~amr_gym.bench.stats.improvement_probabilities`) on the bounded score ``1 - e /
160`` (higher is better, so improvement is a lower error). Variants with one seed have
intervals over tasks only; the table gives the seed count.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from amr_gym.train import dr
from amr_gym.utils import atomic

#: Validation tracks of every ablation (v3's validation split, 2 per training family).
TRACKS = 10


def controller_of(run_dir: Path, model: str = "best_model.zip"):
    """The controller of a run's model zip (the config says which class), loaded
    without unpickling.

    Raises:
        FileNotFoundError: no ``config.json`` or no model zip in ``run_dir``.
    """
    from amr_gym.baselines.learned import RecurrentPolicy
    from amr_gym.baselines.ppo import PPOPolicy
    from amr_gym.baselines.residual import ResidualPolicy

    config_path, path = run_dir / "config.json", run_dir / model
    for p in (config_path, path):
        if not p.is_file():
            raise FileNotFoundError(f"{run_dir}: no {p.name}")
    config = json.loads(config_path.read_text(encoding="utf-8"))
    if "residual_limit_v" in config["features"]:
        return ResidualPolicy(path, name=run_dir.name)
    if config.get("learner", "mlp") == "recurrent":
        return RecurrentPolicy(path, name=run_dir.name)
    return PPOPolicy(path, name=run_dir.name)


def task_errors(policy, tracks: int = TRACKS) -> tuple[list[str], np.ndarray, np.ndarray]:
    """``policy`` on every (world, track) validation task: task names, lap-equivalent
    errors (px) and laps completed (0/1), in task order.
    """
    from amr_gym.bench.stats import lap_equivalent_error

    worlds = list(dr.VALIDATION_WORLDS)
    val = dr.validation_tracks(tracks)
    rows = dr.validation_rows(policy, val)
    e = lap_equivalent_error(
        np.array([r["rms_error_px"] for r in rows]),
        np.array([min(float(r["completion"]), 1.0) for r in rows]),
    )
    names = [f"{w}|{t}" for w in worlds for t in val]
    return names, e, np.array([float(r["completed"]) for r in rows])


def _mean(x: np.ndarray) -> np.ndarray:
    return np.array([float(np.mean(x))])


def summarise(
    errors: dict[str, np.ndarray], laps: dict[str, np.ndarray], *, reps: int = 2000
) -> list[dict[str, Any]]:
    """One row per variant: seeds, laps %, mean lap-equivalent error with its interval,
    and P(variant better than the first variant of ``errors``) with its interval.

    Raises:
        ValueError: matrices of different task counts, or fewer than two variants.
    """
    from amr_gym.bench.stats import (
        LOST_LINE_ERROR_PX,
        improvement_probabilities,
        interval_estimates,
    )

    names = list(errors)
    if len(names) < 2:
        raise ValueError(f"need a reference and at least one variant, got {names}")
    tasks = {m.shape[1] for m in errors.values()}
    if len(tasks) != 1:
        raise ValueError(f"every matrix needs the same tasks, got task counts {sorted(tasks)}")
    point, ci = interval_estimates(errors, func=_mean, reps=reps)
    bounded = {k: 1.0 - v / LOST_LINE_ERROR_PX for k, v in errors.items()}
    ref = names[0]
    pairs = [(n, ref) for n in names[1:]]
    p, p_ci, _ = improvement_probabilities(bounded, pairs, reps=reps)
    rows = []
    for n in names:
        row: dict[str, Any] = {
            "variant": n,
            "seeds": int(errors[n].shape[0]),
            "tasks": int(errors[n].shape[1]),
            "laps_pct": 100.0 * float(laps[n].mean()),
            "lap_eq_px": float(np.ravel(point[n])[0]),
            "lap_eq_low": float(ci[n][0, 0]),
            "lap_eq_high": float(ci[n][1, 0]),
        }
        if n != ref:
            row["poi"] = p[f"{n},{ref}"]
            row["poi_low"], row["poi_high"] = (float(v) for v in p_ci[f"{n},{ref}"])
        rows.append(row)
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown of :func:`summarise`'s rows."""
    ref = rows[0]["variant"]
    lines = [
        f"| variant | seeds | laps % | lap-equivalent error, px [95 %] | P(better than {ref}) |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        poi = f"{r['poi']:.2f} [{r['poi_low']:.2f}, {r['poi_high']:.2f}]" if "poi" in r else "-"
        lines.append(
            f"| {r['variant']} | {r['seeds']} | {r['laps_pct']:.0f} | {r['lap_eq_px']:.1f} "
            f"[{r['lap_eq_low']:.1f}, {r['lap_eq_high']:.1f}] | {poi} |"
        )
    return "\n".join(lines) + "\n"


def parse_variant(text: str) -> tuple[str, list[Path]]:
    """``"label=dir1,dir2"`` as ``(label, [dirs])``.

    Raises:
        ValueError: no ``=``, an empty label or no directory.
    """
    label, sep, dirs = text.rpartition("=")
    paths = [Path(d) for d in dirs.split(",") if d]
    if not sep or not label.strip() or not paths:
        raise ValueError(f"a variant is 'label=dir[,dir...]', got {text!r}")
    return label.strip(), paths


def run(
    variants: Sequence[tuple[str, list[Path]]],
    references: Sequence[str],
    out: Path,
    *,
    model: str = "best_model.zip",
    reps: int = 2000,
) -> str:
    """Score every reference and variant, write ``ablations.csv`` (every task of every
    run), ``ablations.md`` and ``ablations.json`` (the summary rows) under ``out``.
    """
    import torch
    from tqdm.auto import tqdm

    from amr_gym.baselines.loader import load_entry

    torch.set_num_threads(1)  # the networks are small; more threads only contend
    errors: dict[str, np.ndarray] = {}
    laps: dict[str, np.ndarray] = {}
    per_task: list[dict[str, Any]] = []
    jobs = [(r, [None]) for r in references] + [(label, dirs) for label, dirs in variants]
    bar = tqdm(total=sum(len(d) for _, d in jobs), desc="ablations", unit="run")
    for label, dirs in jobs:
        e_rows, l_rows = [], []
        for k, run_dir in enumerate(dirs):
            policy = load_entry(label).controller if run_dir is None else None
            if run_dir is not None:
                policy = controller_of(run_dir, model)
            names, e, done = task_errors(policy)
            e_rows.append(e)
            l_rows.append(done)
            source = "built-in" if run_dir is None else str(run_dir)
            for name, ei, di in zip(names, e, done, strict=True):
                per_task.append(
                    {"variant": label, "run": k, "source": source, "task": name,
                     "lap_eq_px": float(ei), "completed": int(di)}
                )  # fmt: skip
            bar.update(1)
        errors[label], laps[label] = np.array(e_rows), np.array(l_rows)
    bar.close()
    rows = summarise(errors, laps, reps=reps)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(per_task[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(per_task)
    atomic.write_text(out / "ablations.csv", buf.getvalue())
    atomic.write_text(out / "ablations.json", json.dumps(rows, indent=2) + "\n")
    text = table(rows)
    atomic.write_text(out / "ablations.md", text)
    return text


def main(argv: Sequence[str] | None = None) -> int:
    """Command line of ``python -m amr_gym.train.ablations``."""
    parser = argparse.ArgumentParser(prog="python -m amr_gym.train.ablations")
    parser.add_argument("--variant", action="append", default=[], required=True)
    parser.add_argument("--reference", action="append", default=[], required=True)
    parser.add_argument("--model", default="best_model.zip")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    try:
        variants = [parse_variant(v) for v in args.variant]
    except ValueError as exc:
        parser.error(str(exc))
    print(run(variants, args.reference, args.out, model=args.model))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
