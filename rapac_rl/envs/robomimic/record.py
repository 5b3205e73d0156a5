"""Records scripted-expert demos of a RoboMimic task into robomimic's HDF5 layout.

Episode ``k`` (counting kept and dropped ones) is seeded with ``seed + k``; the file keeps
the next ``k`` in ``data.attrs["next_episode"]``, so rerunning the same command appends
the missing demos after an interruption. Only successful episodes are kept unless
``--keep-failures`` is given. See :mod:`rapac_rl.envs.robomimic.writer` for the layout.

Example:
    python -m rapac_rl.envs.robomimic.record --task can --episodes 200 --out demos/can.hdf5
"""

from __future__ import annotations

import argparse
from pathlib import Path


def episode_steps(rollout, obs_keys: list[str]) -> dict:
    """The writer's arrays from a ``return_state`` rollout ``[T]`` of a RobomimicEnv."""
    return dict(
        obs={key: rollout[key].numpy() for key in obs_keys},
        next_obs={key: rollout["next", key].numpy() for key in obs_keys},
        actions=rollout["action"].numpy().astype("float64"),
        rewards=rollout["next", "reward"][..., 0].numpy().astype("float64"),
        states=rollout["sim_state"].numpy(),
    )


def record(task: str, episodes: int, out: str | Path, seed: int = 0,
           keep_failures: bool = False, max_attempts: int | None = None,
           progress: bool = True) -> int:
    """Appends expert demos to ``out`` until it holds ``episodes``; returns the count.

    Stops early after ``max_attempts`` episodes in total (default ``4 * episodes``).
    """
    import torch

    from rapac_rl.envs.robomimic import RobomimicEnv
    from rapac_rl.envs.robomimic.writer import DemoWriter
    from rapac_rl.experts.robomimic import make_expert, run_episode
    from rapac_rl.progress import progress_bar

    torch.set_num_threads(1)
    env = RobomimicEnv(task, seed=seed, terminate_on_success=False, return_state=True)
    expert = make_expert(env)
    obs_keys = [key for key, _ in env.task_spec.obs_keys]
    max_attempts = max_attempts or 4 * episodes
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    with DemoWriter(out, env.env_args) as writer:
        k = int(writer.data.attrs.get("next_episode", 0))
        bar = progress_bar(episodes, f"{task} demos", initial=len(writer), disable=not progress)
        while len(writer) < episodes and k < max_attempts:
            ep = run_episode(env, expert, seed=seed + k)
            if ep.success or keep_failures:
                writer.add(episode_steps(ep.rollout, obs_keys),
                           model_file=env.suite_env.sim.model.get_xml(),
                           seed=seed + k, success=ep.success)
                bar.update(1)
            k += 1
            writer.set_attrs(next_episode=k)
        bar.close()
        return len(writer)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rapac_rl.envs.robomimic.record", description=__doc__.split("\n")[0])
    parser.add_argument("--task", required=True, choices=("can", "square", "transport"))
    parser.add_argument("--episodes", type=int, default=200, help="demos to hold")
    parser.add_argument("--out", type=Path, required=True, help="HDF5 file (appended)")
    parser.add_argument("--seed", type=int, default=0, help="episode k uses seed + k")
    parser.add_argument("--keep-failures", action="store_true")
    parser.add_argument("--max-attempts", type=int, default=None,
                        help="episodes to try in total (default 4 x --episodes)")
    args = parser.parse_args(argv)
    n = record(args.task, args.episodes, args.out, args.seed, args.keep_failures,
               args.max_attempts)
    print(f"{args.out}: {n} demos")


if __name__ == "__main__":
    main()
