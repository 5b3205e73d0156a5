"""How far the revolute joints of a Kinetix level come apart under motor actions.

For each level and action pattern, one scene copy runs ``--steps`` control steps from its
start state and the largest world distance between the two anchors of any revolute
joint is printed (a perfect pivot keeps it at 0). Patterns: ``zero`` (no action),
``const0.3`` / ``const1`` (every motor entry held there) and ``rand0.5`` / ``rand1``
(N(0, s^2) per motor entry, clipped, held for 2 steps, seed 0). ``--motor-power`` and
``--iterations`` override the motor-law constant and pymunk's solver iterations, to see
which of the two the gap comes from.

    python benchmarks/kinetix_joint_gaps.py grasp_easy catapult mjc_half_cheetah
"""

from __future__ import annotations

import argparse

import numpy as np

from rapac_rl.envs.kinetix import LEVELS, SceneBatch
from rapac_rl.envs.kinetix.batch import pivot_gaps
from rapac_rl.envs.kinetix import builder
from rapac_rl.envs.kinetix.scene import load_scene

PATTERNS = ("zero", "const0.3", "const1", "rand0.5", "rand1")


def max_gap(level: str, pattern: str, steps: int) -> float:
    scene, sim, rng = load_scene(level), SceneBatch(level, 1), np.random.default_rng(0)
    action, worst = np.zeros((1, 6)), 0.0
    for t in range(steps):
        if pattern.startswith("const"):
            action[0, :4] = float(pattern[5:])
        elif pattern.startswith("rand") and t % 2 == 0:
            action[0, :4] = np.clip(rng.normal(0.0, float(pattern[4:]), 4), -1, 1)
        sim.step(action)
        gaps = pivot_gaps(scene, sim.body_poses())[0]
        worst = max(worst, float(gaps.max()) if gaps.size else 0.0)
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("levels", nargs="+", choices=LEVELS, metavar="LEVEL")
    parser.add_argument("--steps", type=int, default=60, help="control steps (default: %(default)s)")
    parser.add_argument("--motor-power", type=float, default=builder.MOTOR_POWER,
                        help="motor-law constant (default: %(default)s, Kinetix's)")
    parser.add_argument("--iterations", type=int, default=builder.SOLVER_ITERATIONS,
                        help="pymunk solver iterations (default: %(default)s)")
    args = parser.parse_args()
    builder.MOTOR_POWER, builder.SOLVER_ITERATIONS = args.motor_power, args.iterations
    print(f"largest revolute anchor gap (m) over {args.steps} steps; motor power {args.motor_power:g}, "
          f"{args.iterations} solver iterations")
    print("level".ljust(18) + "".join(p.rjust(10) for p in PATTERNS))
    for level in args.levels:
        print(level.ljust(18) + "".join(f"{max_gap(level, p, args.steps):10.3f}" for p in PATTERNS))


if __name__ == "__main__":
    main()
