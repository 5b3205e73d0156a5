"""``python -m rapac_rl.envs.robomimic.record --task can ...``: an alias of ``python -m rapac_rl.demos
robomimic/can ...`` (:mod:`rapac_rl.cli.robomimic_demos`), kept for the scripts that call it;
and :func:`episode_steps`, the demo writer's arrays of one recorded or replayed episode."""

from __future__ import annotations

import sys

PROG = "python -m rapac_rl.envs.robomimic.record"


def episode_steps(rollout, obs_keys: list[str]) -> dict:
    """The writer's arrays from a ``return_state`` rollout ``[T]`` of a RobomimicEnv."""
    return dict(
        obs={key: rollout[key].numpy() for key in obs_keys},
        next_obs={key: rollout["next", key].numpy() for key in obs_keys},
        actions=rollout["action"].numpy().astype("float64"),
        rewards=rollout["next", "reward"][..., 0].numpy().astype("float64"),
        states=rollout["sim_state"].numpy(),
    )


def main(argv: list[str] | None = None) -> int:
    from rapac_rl.arguments import ArgumentParser
    from rapac_rl.cli.demos import main as demos
    from rapac_rl.envs.robomimic.tasks import TASKS

    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0].replace("\n", " "),
                            epilog="Every other flag as python -m rapac_rl.demos (--episodes, --out, --seed, "
                            "--keep-failures, --max-attempts, --from-record, --save-record, --workers).")
    parser.add_argument("--task", required=True, choices=TASKS)
    known, rest = parser.parse_known_args(argv)
    return demos([f"robomimic/{known.task}", *rest], prog=PROG)


if __name__ == "__main__":
    sys.exit(main())
