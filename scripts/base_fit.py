"""How well a RoboMimic base fits its own demonstrations where grasps are decided.

    python scripts/base_fit.py --task robomimic/square_abs --demos data/robomimic/square_abs.hdf5 \
        --checkpoint pretrained/robomimic_square_abs/seed0/base/final.pt

Prints, on the demonstrations the base was trained on:

- for every quaternion of the observation (the task's low-dim layout), how often it jumps by
  more than 1 in one entry between two steps of an episode (robosuite returns ``w >= 0``, so a
  quaternion near ``w = 0`` flips between ``q`` and ``-q``);
- the base's open-loop error a few steps before each of the expert's gripper closings: the
  summed position actions of the first K sampled steps against the expert's, beside the
  expert's own magnitude;
- how much the sampled chunks there move when one quaternion's sign is flipped (the same
  noise): 0 for a base that encodes them sign-free.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from rapac_rl.data.robomimic_hdf5 import load_robomimic_hdf5
from rapac_rl.data.robomimic_low_dim import LOW_DIM
from rapac_rl.policies.checkpoint import load_policy

GRIPPER = 6  # the gripper entry of a Panda arm's action


def closings(demos) -> np.ndarray:
    """Indices of the steps where the expert's gripper command turns from open to closed."""
    grip, episode = demos["action"][:, GRIPPER].numpy(), demos["episode"].numpy()
    return np.where((grip[1:] > 0) & (grip[:-1] < 0) & (episode[1:] == episode[:-1]))[0] + 1


def vector(values: torch.Tensor) -> str:
    return "[" + ", ".join(f"{x:.3f}" for x in values.tolist()) + "]"


@torch.no_grad()
def sampled(policy, obs: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
    return policy.action_norm.denormalize(policy.sample(policy.obs_norm.normalize(obs), noise.clone()))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python scripts/base_fit.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", required=True, choices=[f"robomimic/{t}" for t in LOW_DIM])
    parser.add_argument("--demos", required=True, help="the robomimic-layout HDF5 the base was trained on")
    parser.add_argument("--checkpoint", required=True, help="the base checkpoint")
    parser.add_argument("--before", type=int, nargs="+", default=[40, 24, 16, 8],
                        help="steps before each closing where the chunk is sampled (default: 40 24 16 8)")
    parser.add_argument("--steps", type=int, default=8, help="K: the sampled steps summed (default: 8)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampling noise (default: 0)")
    args = parser.parse_args(argv)

    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    layout = LOW_DIM[args.task.partition("/")[2]]
    demos = load_robomimic_hdf5(args.demos)
    policy = load_policy(args.checkpoint, task=args.task)
    obs, actions, episode = demos["observation"], demos["action"], demos["episode"].numpy()
    same = episode[1:] == episode[:-1]
    print(f"{args.task}: {len(np.unique(episode))} demonstrations, {len(episode):,} steps; base {args.checkpoint} "
          f"(normalizer {policy.obs_norm.extra_repr()})")
    for start in layout.quaternions:
        q = obs[:, start:start + 4].numpy()
        jumps = int(((np.abs(q[1:] - q[:-1]).max(1) > 1.0) & same).sum())
        print(f"  quaternion at {start}: {jumps:,} sign flips within episodes; w in [{q[:, 3].min():.3f}, {q[:, 3].max():.3f}]")

    To, H, K = policy.obs_horizon, policy.config.horizon, args.steps
    print(f"open loop before the expert's gripper closings (first {K} of {H} sampled steps; x, y, z position actions):")
    for before in args.before:
        idx = [c - before for c in closings(demos)
               if c - before - To + 1 >= 0 and episode[c - before - To + 1] == episode[c] == episode[c - before + H - 1]]
        window = torch.stack([obs[i - To + 1:i + 1] for i in idx])
        target = torch.stack([actions[i:i + H] for i in idx])
        noise = torch.randn(len(idx), H, actions.shape[-1])
        chunk = sampled(policy, window, noise)
        error = (chunk - target)[:, :K, :3].sum(1).abs().mean(0)
        scale = target[:, :K, :3].sum(1).abs().mean(0)
        moves = []
        for start in layout.quaternions:
            flipped = window.clone()
            flipped[..., start:start + 4] *= -1
            moves.append(f"{start}: {vector((sampled(policy, flipped, noise) - chunk)[:, :K, :3].sum(1).abs().mean(0))}")
        print(f"  {before:3d} steps before ({len(idx)} windows): error {vector(error)} against the expert's {vector(scale)}")
        print(f"      the chunks move by, with the sign of one quaternion flipped, {'; '.join(moves)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
