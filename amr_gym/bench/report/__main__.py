"""``python -m amr_gym.bench.report NAME [PATH]``: render a committed result set again
from its episode rows (no episode is run) and publish it anew.

``NAME`` is a protocol of :data:`~amr_gym.bench.protocols.PROTOCOLS` (``default``, ``v2``,
``v3``: the set ``results/<result set>``, or ``PATH``) or ``stats`` (``results/stats/``
from ``results/leaderboard/leaderboard_episodes.csv``).
"""

from __future__ import annotations

import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    """Render the set ``argv[0]`` (at ``argv[1]``, if given); print the files written."""
    from amr_gym.bench import runner
    from amr_gym.bench.protocols import PROTOCOLS, protocol_by_name
    from amr_gym.bench.report import read_rows
    from amr_gym.bench.report.statistics import v1_report

    if not argv or argv[0] not in (*PROTOCOLS, "stats"):
        print(f"usage: python -m amr_gym.bench.report {{{','.join(PROTOCOLS)},stats}} [PATH]")
        return 2
    name, path = argv[0], Path(argv[1]) if len(argv) > 1 else None
    if name == "stats":
        print(v1_report())
        return 0
    protocol = protocol_by_name(name)
    path = path or Path("results") / protocol.result_set
    if protocol.report != "v1":
        files = runner.rewrite(protocol, path)
    else:
        rows = read_rows(protocol, path)
        protocol = protocol_by_name(name, rows[0]["plant"])
        seeds = Path("results/ppo/seeds.md")
        # the shipped PPO's training seeds close the kinematic set (the CLI adds them)
        kinematic = name == "default" and rows[0]["plant"] == "kinematic"
        extra = (seeds.read_text(encoding="utf-8"),) if kinematic and seeds.exists() else ()
        result = runner.RunResult(protocol, protocol.check_tiers(None), rows=rows,
                                  extra_sections=extra)  # fmt: skip
        files = runner.write(result, path.parent)
    print("\n".join(str(f) for f in files))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
