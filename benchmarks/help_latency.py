"""Wall time of every command's ``--help``, against the one-second target (a fresh interpreter each run).

Run: python benchmarks/help_latency.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

COMMANDS = (
    "rapac_rl.eval", "rapac_rl.train", "rapac_rl.demos", "rapac_rl.export", "rapac_rl.cli.kinetix_expert_eval",
    "rapac_rl.cli.robomimic_expert_eval", "rapac_rl.cli.kinetix_levels", "rapac_rl.cli.kinetix_pictures",
    "rapac_rl.envs.robomimic.record",
)
TARGET_S = 1.0


def help_seconds(module: str) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", module, "--help"], check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs per command; the median is shown (default: 5)")
    args = parser.parse_args()
    bare = statistics.median(help_seconds("json.tool") for _ in range(args.repeats))
    print(f"{'command':44s} {'median s':>9s} {'/ target':>9s}   (a bare interpreter: {bare:.2f} s)")
    for module in COMMANDS:
        median = statistics.median(help_seconds(module) for _ in range(args.repeats))
        print(f"python -m {module:34s} {median:9.2f} {median / TARGET_S:9.2f}")


if __name__ == "__main__":
    main()
