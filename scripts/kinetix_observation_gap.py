"""The port's observation against the original Kinetix's, one control step at a time.

Steps a level in the pymunk port (``KinetixEnv``) and in the original (``ReferenceKinetixEnv``,
the port's observation computed from the reference's bodies) side by side from the start state,
no action noise, under the same actions: one held action (``--action``) or seeded uniform
random actions (thrusters clipped to [0, 1] by the env, as every action is). Prints, after each
of ``--marks`` steps, the largest |port - reference| of every moving feature (x, y, cos, sin,
vx, vy, w) over the scene's bodies and the copies, with the body it is on; with ``--body``, that
body's values in both. This is what a policy trained on the port sees differ in the original,
so it localises a port difference to a body and a feature within a step or two, before the
open-loop drift of ``python -m rapac_rl.cli.kinetix_fidelity`` compounds it.

Needs the reference venv (``scripts/kinetix_reference_setup.sh``).

Example (from a shell):
    python scripts/kinetix_observation_gap.py cartpole_thrust --action 0,0,0,0,1,0 --marks 1 2 --body 4
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from rapac_rl.arguments import ArgumentParser, fail, float_vector, positive_int

MOVING = ("x", "y", "cos", "sin", "vx", "vy", "w")


def main(argv: list[str] | None = None) -> int:
    from rapac_rl.envs.kinetix import LEVELS

    parser = ArgumentParser(prog="python scripts/kinetix_observation_gap.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("level", choices=LEVELS, help="the Kinetix level")
    parser.add_argument("--action", type=float_vector(6), help="one action held throughout, 6 comma-separated numbers "
                                         "(default: uniform random in [-1, 1] every step)")
    parser.add_argument("--copies", type=positive_int, default=4, help="env copies, each its own "
                                                                       "random sequence (default: 4)")
    parser.add_argument("--marks", type=positive_int, nargs="+", default=[1, 2, 5, 10, 25, 50],
                        help="steps after which the gap is printed (default: 1 2 5 10 25 50)")
    parser.add_argument("--body", type=int, help="also print this scene body's features in both")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random actions (default: 0)")
    args = parser.parse_args(argv)

    from rapac_rl.envs.kinetix.env import KinetixEnv
    from rapac_rl.envs.kinetix.observation import FEATURES
    from rapac_rl.envs.kinetix.reference import reference_available
    from rapac_rl.envs.kinetix.reference_env import ReferenceKinetixEnv

    n, steps = args.copies, max(args.marks)
    held = None if args.action is None else np.asarray(args.action, dtype=np.float32)
    port = KinetixEnv(args.level, n, action_noise=0.0, seed=0)
    bodies = len(port.sim.plan.scene.bodies)
    if args.body is not None and not 0 <= args.body < bodies:
        raise fail(f"--body: {args.body} is not a body of {args.level} (0..{bodies - 1})")
    if not reference_available():
        raise fail("the reference venv is missing: run scripts/kinetix_reference_setup.sh first")
    reference = ReferenceKinetixEnv(args.level, n, action_noise=0.0, seed=0)
    rng = np.random.default_rng(args.seed)
    how = f"--action {','.join(f'{v:g}' for v in held)}" if held is not None else f"random actions (seed {args.seed})"
    print(f"{args.level}: port - reference observation, {how}, {n} copies; max |gap| over bodies and copies (body)")
    try:
        td_port, td_reference = port.reset(), reference.reset()
        for t in range(1, steps + 1):
            action = torch.as_tensor(np.tile(held, (n, 1)) if held is not None else rng.uniform(-1, 1, (n, 6)),
                                     dtype=torch.float32)
            td_port = port.step(td_port.set("action", action.clone()))["next"]
            td_reference = reference.step(td_reference.set("action", action.clone()))["next"]
            if t not in args.marks:
                continue
            ours = td_port["observation"].numpy().reshape(n, bodies, len(FEATURES))[..., :len(MOVING)]
            theirs = td_reference["observation"].numpy().reshape(n, bodies, len(FEATURES))[..., :len(MOVING)]
            gap = np.abs(ours - theirs).max(axis=0)
            print(f"step {t:3d}  " + "  ".join(f"{name} {gap[:, j].max():.4f} ({gap[:, j].argmax()})"
                                             for j, name in enumerate(MOVING)))
            if args.body is not None:
                for side, values in (("port", ours), ("reference", theirs)):
                    row = "  ".join(f"{name} {values[0, args.body, j]:+.5f}" for j, name in enumerate(MOVING))
                    print(f"  body {args.body}, copy 0, {side:9s} {row}")
    finally:
        reference.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
