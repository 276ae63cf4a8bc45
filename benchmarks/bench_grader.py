"""Cost of grading through the sandbox: the paper's lead driven in-process and the same
lead in a sandboxed student process (pipe round trip per step), on the same episodes,
measured in one run; prints the ratio and the median round trip.

Run: ``python benchmarks/bench_grader.py [--episodes N]``. The sandbox's start-up
(a fresh interpreter importing the package) is timed separately.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from amr_gym.baselines.classical import LeadCompensator
from amr_gym.classroom import criteria, secret
from amr_gym.classroom.sandbox import Sandbox, StudentController

TEMPLATE = Path(__file__).resolve().parents[1] / "assignments" / "beat_lead" / "student.py"


def main() -> None:
    """Time both routes and print the ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=4)
    args = parser.parse_args()
    key = secret.Secret(b"benchmark secret, not a real one")
    episodes = criteria.beat_lead_episodes(key, args.episodes, 1)
    criteria.run_all(LeadCompensator(), episodes, None, "lead")  # warm-up: builds the tracks
    t0 = time.perf_counter()
    direct = criteria.run_all(LeadCompensator(), episodes, None, "lead")
    t_direct = time.perf_counter() - t0
    t0 = time.perf_counter()
    with Sandbox(TEMPLATE, "beat_lead") as box:
        t_start = time.perf_counter() - t0
        t1 = time.perf_counter()
        boxed = criteria.run_all(StudentController(box), episodes, None, "student")
        t_boxed = time.perf_counter() - t1
        median = box.median_response_s()
    steps = sum(e.row["steps"] for e in direct)
    same = all(
        a.row["rms_error_px"] == b.row["rms_error_px"] for a, b in zip(direct, boxed, strict=True)
    )
    print(f"{len(episodes)} episodes, {steps} steps; identical rows: {same}")
    print(f"in-process {t_direct:.2f} s, sandboxed {t_boxed:.2f} s: ratio {t_boxed / t_direct:.1f}")
    print(f"median round trip {1e3 * median:.3f} ms (budget 50 ms); start-up {t_start:.1f} s")


if __name__ == "__main__":
    main()
