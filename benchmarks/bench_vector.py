"""The native vector env against its own kernels, Gymnasium's sync vectorisation and the
SB3 ceiling, measured in one run; writes its section of ``results/benchmarks.md``.

Run: ``python benchmarks/bench_vector.py [--n 1024] [--threads 1] [--no-train]``.

Every figure is a ratio of two rates measured in this run, one after the other, so a busy
machine slows both (the load average is written next to them; re-run on a quiet machine
for the absolute numbers). Rows:

- *kernels, bare loop*: the batch kernels of :mod:`amr_gym.plants._batch_kernels` called
  on the env's own arrays in a Python loop, the lead compensator acting on the delivered
  centroid, on the env's number of kernel threads (``--threads``; before, numba's
  default of every core, which flattered the kernels on an idle machine): the limit of
  the env, reported as microseconds per robot and step;
- *vector env*: ``gym.make_vec(..., vectorization_mode="vector_entry_point")``, the same
  robots, tracks and controller (batched lead, :class:`amr_gym.baselines.batched.BatchLead`);
- *sync*: Gymnasium's ``SyncVectorEnv`` (what ``gym.make_vec(...,
  vectorization_mode="sync")`` builds) of the same N scalar envs, one track each;
- *SB3 PPO*: ``PPO.learn`` of the training config on the native VecEnv against the same
  PPO on a VecEnv whose step costs nothing (same spaces, same n_envs);
- *memory*: peak RSS of a fresh process holding N = 4096 robots on the 200 training tracks;
- *batched evaluation*: the protocol's 45 episodes per entry, scalar loop against batched;
- *wall time to a good policy* (unless ``--no-train``): PPO from scratch with the default
  config, the checkpoint selected on the validation tracks, scored once on the protocol's
  held-out tracks.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import amr_gym  # noqa: F401  (registers AMRTrack-v0)
from amr_gym.baselines.batched import BatchLead
from amr_gym.baselines.classical import LeadCompensator
from amr_gym.bench.scoring import write_atomic

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _sections import markers, write_section  # noqa: E402

START, END = markers("bench_vector")
#: Tracks of the step-rate rows: ones on which the lead keeps the line for the timed
#: steps, so that the env and the bare kernels do the same work (a robot that loses the
#: line is reset by its scalar plant in Python, 0.1-0.3 ms each: an env whose robots fail
#: every hundred steps pays that, the bare kernels do not).
TRACKS = ["competition", "oval"]
#: Timings of the kernels and of the env, interleaved; the best of each is reported.
REPEATS = 3


def load() -> str:
    """The load averages, as ``uptime`` prints them."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def vector_rates(plant: str, n: int, steps: int, threads: int) -> dict[str, float]:
    """Steps/s (robot steps) of the bare kernels, the vector env and the sync env."""
    import numba

    kwargs = dict(plant=plant, track=TRACKS, measurement_noise_px=1.0, start_offset_px=10.0)
    env = gym.make_vec("AMRTrack-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    venv = env.unwrapped
    venv.num_threads = threads
    lead = BatchLead(LeadCompensator())

    def run_env() -> float:
        obs, _ = env.reset(seed=0)
        lead.reset(n)
        env.step(lead.act(obs))  # warm-up
        t0 = time.perf_counter()
        for _ in range(steps):
            obs, *_ = env.step(lead.act(obs))
        return n * steps / (time.perf_counter() - t0)

    def run_kernels() -> float:
        env.reset(seed=0)
        lead.reset(n)
        active = np.ones(n, dtype=np.bool_)
        centroid = venv._centroid.copy()
        numba.set_num_threads(threads)  # the env's own threads (numba's default is all cores)
        t0 = time.perf_counter()
        for _ in range(steps):
            dv = lead.act(np.nan_to_num(centroid, nan=160.0)[:, None])[:, 0].astype(np.float64)
            venv._simulate(active, dv)  # the kernels the env runs (serial at 1 thread)
            venv._finish(active, dv)  # bk.finish_step, after refilling spent noise blocks
            centroid = venv._centroid
        rate = n * steps / (time.perf_counter() - t0)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        return rate

    run_kernels()  # compile / load the kernels
    # Interleaved, best of REPEATS each: a burst of load on a shared machine slows one
    # timing, not the ratio.
    kernels, vector = [], []
    for _ in range(REPEATS):
        kernels.append(run_kernels())
        vector.append(run_env())
    out = {"kernels": max(kernels), "vector": max(vector)}
    # gym.make_vec(..., "sync") with one track per sub-env: its SyncVectorEnv, built here.
    scalar = {k: v for k, v in kwargs.items() if k != "track"}
    fns = [
        functools.partial(gym.make, "AMRTrack-v0", track=TRACKS[i % len(TRACKS)], **scalar)
        for i in range(n)
    ]
    sync = gym.vector.SyncVectorEnv(fns)
    obs, _ = sync.reset(seed=0)
    lead.reset(n)
    sync_steps = max(steps // 10, 5)
    t0 = time.perf_counter()
    for _ in range(sync_steps):
        obs, *_ = sync.step(lead.act(obs))
    out["sync"] = n * sync_steps / (time.perf_counter() - t0)
    sync.close()
    return out


def zero_cost_vec_env(n: int, size: int):
    """A VecEnv of the training env's spaces whose step costs (almost) nothing; an
    episode ends every 1000 steps, as the training's time limit does.
    """
    if True:  # keeps the class body's indentation
        from gymnasium import spaces
        from stable_baselines3.common.vec_env.base_vec_env import VecEnv

        class _Zero(VecEnv):
            def __init__(self) -> None:
                box = spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)
                super().__init__(n, box, spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32))
                self.obs = np.zeros((n, size), np.float32)
                self.t = 0

            def reset(self):
                return self.obs.copy()

            def step_async(self, actions):
                pass

            def step_wait(self):
                self.t += 1
                done = np.full(n, self.t % 1000 == 0)
                infos = [{} for _ in range(n)]
                if done[0]:
                    for info in infos:
                        info["terminal_observation"] = self.obs[0]
                return self.obs.copy(), np.zeros(n, np.float32), done, infos

            def close(self):
                pass

            def get_attr(self, name, indices=None):
                return [None] * n

            def set_attr(self, name, value, indices=None):
                pass

            def env_method(self, name, *args, indices=None, **kwargs):
                return [None] * n

            def env_is_wrapped(self, wrapper_class, indices=None):
                return [False] * n

        return _Zero()


def trainer_rates(steps: int) -> dict[str, float]:
    """PPO.learn steps/s on the native VecEnv and on the zero-cost one (default config)."""
    import torch
    from stable_baselines3.common.vec_env import VecMonitor

    from amr_gym.baselines.ppo import FeatureConfig
    from amr_gym.train import ppo

    torch.set_num_threads(1)
    config = ppo.load_config()
    size = FeatureConfig.from_dict(config["features"]).size
    out = {}
    for label in ("zero-cost", "native"):
        if label == "native":
            venv = ppo.make_vec_env(config, 0, None)
        else:
            venv = VecMonitor(zero_cost_vec_env(int(config["n_envs"]), size))
        model = ppo.make_model(config, venv, 0, None)
        model.learn(int(config["n_envs"]) * int(config["ppo"]["n_steps"]))  # warm-up
        t0 = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        out[label] = steps / (time.perf_counter() - t0)
    out["n_envs"] = int(config["n_envs"])
    return out


_MEMORY = """
import resource, numpy as np, gymnasium as gym, amr_gym
from amr_gym.bench import protocol
env = gym.make_vec("AMRTrack-v0", num_envs=4096, vectorization_mode="vector_entry_point",
                   track=list(protocol.TRAIN_TRACKS), measurement_noise_px=1.0)
env.reset(seed=0)
for _ in range(50):
    env.step(np.zeros((4096, 1), np.float32))
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def memory_mib() -> float:
    """Peak RSS, MiB, of a fresh process with 4096 kinematic robots."""
    out = subprocess.run(
        [sys.executable, "-c", _MEMORY], capture_output=True, text=True, check=True
    )
    return int(out.stdout.strip().splitlines()[-1]) / 1024


def evaluation_times() -> dict[str, tuple[float, float]]:
    """Seconds of the protocol's episodes, scalar loop and batched, per entry."""
    from amr_gym.baselines.pid import PIDController
    from amr_gym.baselines.ppo import shipped_policy
    from amr_gym.bench import protocol
    from amr_gym.bench.batched import evaluate_batched
    from amr_gym.bench.evaluation import evaluate

    p = protocol.default_protocol()
    out = {}
    for make in (LeadCompensator, PIDController, shipped_policy):
        times = []
        for fn in (evaluate, evaluate_batched):
            t0 = time.perf_counter()
            fn(make(), tracks=p.tracks, seeds=p.seeds, env_kwargs=p.env_kwargs)
            times.append(time.perf_counter() - t0)
        out[make().name] = (times[0], times[1])
    return out


def train_to_good_policy(run_dir: Path, train: bool, load_avg: str) -> dict:
    """Train with the default config into ``run_dir`` (or reuse the run there), then score
    its validation-selected model on the test tracks (once, after training). Writes
    ``results/ppo/curve_wall.png`` and ``results/ppo/vector_training.json``.
    """
    from amr_gym.baselines.ppo import PPOPolicy
    from amr_gym.bench import protocol, scoring
    from amr_gym.bench.batched import evaluate_batched
    from amr_gym.train import ppo

    if train:
        ppo.train(ppo.load_config(), run_dir, progress_bar=False)
    summary = json.loads((run_dir / "summary.json").read_text())
    config = json.loads((run_dir / "config.json").read_text())
    p = protocol.default_protocol()
    rows = evaluate_batched(
        PPOPolicy(run_dir / "best_model.zip"),
        tracks=p.tracks,
        seeds=p.seeds,
        env_kwargs=p.env_kwargs,
        name="PPO (native vector env)",
    )
    agg = scoring.aggregate(rows)
    record = {
        "env_steps": summary["timesteps"],
        "wall_clock_s": summary["wall_clock_s"],
        "load_average_during_benchmark": load_avg,
        "n_envs": config["n_envs"],
        "vec_env": config.get("vec_env"),
        "ppo": config["ppo"],
        "selection": "best validation score (laps completed, then RMS error) on "
        f"{config['eval']['tracks']} validation tracks, every {config['eval_every']} steps",
        "test_protocol": {k: agg[k] for k in ("completed", "rms_error_px", "rms_dv")},
    }
    write_atomic(Path("results/ppo/vector_training.json"), scoring.to_json(record))
    plot_wall_curve(run_dir / "eval.csv", Path("results/ppo/eval.csv"))
    ppo_cfg = config["ppo"]
    label = (
        f"n_envs {config['n_envs']}, n_steps {ppo_cfg['n_steps']}, batch "
        f"{ppo_cfg['batch_size']}, {ppo_cfg['n_epochs']} epochs, lr {ppo_cfg['learning_rate']}"
    )
    return {
        "wall_s": summary["wall_clock_s"],
        "steps": summary["timesteps"],
        "config": label,
        **agg,
    }


def plot_wall_curve(native_csv: Path, dummy_csv: Path) -> Path:
    """Validation RMS error and laps against wall-clock: this run (native vector env) and
    the shipped model's run (4 envs in a DummyVecEnv).
    """
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for path, label in ((native_csv, "native vector env"), (dummy_csv, "DummyVecEnv (shipped)")):
        if not path.exists():
            continue
        with path.open(encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        wall = [float(r["wall_s"]) for r in rows]
        ax1.plot(wall, [float(r["rms_error_px"]) for r in rows], "o-", ms=3, label=label)
        ax2.plot(wall, [100 * float(r["completed"]) for r in rows], "s-", ms=3, label=label)
    ax1.axhline(16.0, color="gray", ls=":", label="16 px")
    ax1.set_yscale("log")
    ax1.set_ylabel("validation RMS error, px")
    ax1.legend()
    ax2.axvline(120.0, color="gray", ls=":", label="120 s")
    ax2.set_ylabel("validation laps, %")
    ax2.set_xlabel("wall-clock, s (2 cores, shared)")
    ax2.legend(loc="lower right")
    fig.suptitle("PPO on AMRTrack-v0: learning curve against wall time")
    fig.tight_layout()
    out = Path("results/ppo/curve_wall.png")
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def report(args, rates, trainer, mem, evals, trained, loads) -> str:
    """The markdown section."""
    lines = [
        START,
        "## Native vector env (`benchmarks/bench_vector.py`)",
        "",
        f"Regenerate with `python benchmarks/bench_vector.py` (N = {args.n}, "
        f"{args.threads} kernel thread(s), {platform.machine()}, Python "
        f"{platform.python_version()}, {os.cpu_count()} cores). Load average (1, 5, 15 min) "
        f"at the start {loads[0]}, at the end {loads[1]}: on a busy machine every rate is "
        "low, the ratios are the figures to compare.",
        "",
        "| plant | kernels, us/robot/step | kernels steps/s | vector env steps/s | "
        "env / kernels (>= 0.7) | sync steps/s | env / sync (>= 20) |",
        "|---|---|---|---|---|---|---|",
    ]
    for plant, r in rates.items():
        lines.append(
            f"| {plant} | {1e6 / r['kernels']:.2f} | {r['kernels']:.0f} | {r['vector']:.0f} | "
            f"{r['vector'] / r['kernels']:.2f} | {r['sync']:.0f} | {r['vector'] / r['sync']:.1f} |"
        )
    if trainer:
        ratio = trainer["native"] / trainer["zero-cost"]
        lines += [
            "",
            f"SB3 PPO (default config, n_envs = {trainer['n_envs']}, 1 torch thread): "
            f"{trainer['native']:.0f} steps/s on the native VecEnv, {trainer['zero-cost']:.0f} "
            f"on a zero-cost VecEnv: **{ratio:.2f} x the ceiling** (target >= 0.7).",
        ]
    if mem is not None:
        lines += ["", f"Memory: 4096 kinematic robots on 200 tracks, peak RSS {mem:.0f} MiB "
                  "(target < 1024 MiB)."]  # fmt: skip
    if evals:
        lines += ["", "| entry | scalar loop, s | batched, s | speed-up |", "|---|---|---|---|"]
        for name, (a, b) in evals.items():
            lines.append(f"| {name} | {a:.2f} | {b:.2f} | {a / b:.1f} |")
    if trained:
        lines += [
            "",
            f"Wall time to a good policy: PPO from scratch ({trained['config']}), "
            f"{trained['steps']} env-steps in {trained['wall_s']:.0f} s wall (target <= 120 s); "
            f"the validation-selected model on the protocol's held-out tracks: "
            f"{trained['rms_error_px']:.1f} px RMS (target <= 16), laps completed "
            f"{100 * trained['completed']:.0f} % (target 100 %).",
        ]
    lines.append(END)
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print and write the section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1024, help="robots")
    parser.add_argument("--steps", type=int, default=200, help="timed steps")
    parser.add_argument("--threads", type=int, default=1, help="kernel threads")
    parser.add_argument("--trainer-steps", type=int, default=65536)
    parser.add_argument("--no-train", action="store_true", help="skip the training run")
    parser.add_argument(
        "--run", type=Path, default=Path("runs/bench_vector"), help="training run directory"
    )
    parser.add_argument(
        "--reuse-run", action="store_true", help="score the run in --run instead of training"
    )
    parser.add_argument("--only-train", action="store_true", help="only the training row")
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks.md"))
    args = parser.parse_args(argv)
    start = load()
    rates, trainer, mem, evals = {}, None, None, None
    if not args.only_train:
        for plant in ("kinematic", "identified"):
            rates[plant] = vector_rates(plant, args.n, args.steps, args.threads)
            print(plant, json.dumps(rates[plant]), flush=True)
        trainer = trainer_rates(args.trainer_steps)
        print("trainer", trainer, flush=True)
        mem = memory_mib()
        print("memory MiB", mem, flush=True)
        evals = evaluation_times()
        print("evaluation", evals, flush=True)
    trained = None
    if not args.no_train:
        trained = train_to_good_policy(args.run, not args.reuse_run, start)
    print("trained", trained, flush=True)
    section = report(args, rates, trainer, mem, evals, trained, (start, load()))
    write_section(args.out, "bench_vector", section.rstrip("\n"))
    print(section)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
