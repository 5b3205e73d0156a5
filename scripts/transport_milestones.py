"""How far a Transport base gets: the first step each stage of the task is reached.

    python scripts/transport_milestones.py --checkpoint pretrained/robomimic_transport_abs/seed0/base/final.pt
    python scripts/transport_milestones.py --expert

Rolls out a RoboMimic Transport base delay-free (each chunk sampled from the last
``obs_horizon`` observations where the previous one's first K actions end, as Naive at
d = 0; the initial noise N(0, I) times ``--noise-scale``), or the scripted expert, and prints
for each milestone how many episodes reached it and at which step (median), from the
simulator's state:

- ``lid_lifted``: the start bin's lid 4 cm above where it began;
- ``hammer_lifted``: the hammer 5 cm above where it began;
- ``hammer_presented``: robot 0's grasp point on the hammer within 5 cm of the hand-over pose;
- ``hammer_in_target_bin``: robosuite's own check (hammer touching the target bin's floor);
- ``trash_lifted`` and ``trash_in_trash_bin`` (robosuite's check) for robot 1's side;
- ``success``: both in their bins at once (the task's success).

A base that never lifts the lid fails at the task's first stage; one that presents the
hammer but never hands it over fails between the arms.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from tensordict import TensorDict

from rapac_rl.envs.robomimic.env import RobomimicEnv
from rapac_rl.experts.robomimic.transport import GRASP0, HANDOVER, TransportExpert
from rapac_rl.progress import progress_bar

MILESTONES = ("lid_lifted", "hammer_lifted", "hammer_presented", "hammer_in_target_bin",
              "trash_lifted", "trash_in_trash_bin", "success")


class MilestoneTracker:
    """The first step each milestone holds in one episode of ``env``."""

    def __init__(self, env: RobomimicEnv):
        self.env, self.scene = env, TransportExpert(env)
        self.lid0, self.hammer0 = self.scene._pos("lid")[2], self.scene._pos("payload")[2]
        self.trash0 = self.scene.trash[2]
        self.first: dict[str, int] = {}

    def update(self, step: int) -> None:
        scene, transport = self.scene, self.env.suite_env.transport
        held = {
            "lid_lifted": scene._pos("lid")[2] > self.lid0 + 0.04,
            "hammer_lifted": scene._pos("payload")[2] > self.hammer0 + 0.05,
            "hammer_presented": np.linalg.norm(scene.hammer_point(GRASP0) - HANDOVER) < 0.05,
            "hammer_in_target_bin": transport.payload_in_target_bin,
            "trash_lifted": scene.trash[2] > self.trash0 + 0.04,
            "trash_in_trash_bin": transport.trash_in_trash_bin,
            "success": self.env.success(),
        }
        for name, now in held.items():
            if now and name not in self.first:
                self.first[name] = step


def expert_episodes(episodes: int, seed: int) -> list[dict[str, int]]:
    reached, bar = [], progress_bar(episodes, "expert episodes")
    for episode in range(episodes):
        env = RobomimicEnv("transport", seed=seed + episode, terminate_on_success=False)
        env.reset()
        expert, tracker = TransportExpert(env), MilestoneTracker(env)
        for step in range(env.horizon):
            env.suite_env.step(expert.act())
            tracker.update(step + 1)
            if "success" in tracker.first:
                break
        reached.append(tracker.first)
        bar.update()
    bar.close()
    return reached


@torch.no_grad()
def policy_episodes(checkpoint: str, episodes: int, seed: int, execute: int,
                    noise_scale: float) -> list[dict[str, int]]:
    from rapac_rl.policies.checkpoint import load_policy

    torch.manual_seed(seed)
    policy = load_policy(checkpoint, task="robomimic/transport")
    frames, horizon = policy.obs_horizon, policy.config.horizon
    envs = [RobomimicEnv("transport", seed=seed + e, terminate_on_success=False) for e in range(episodes)]
    history = []
    for env in envs:
        obs = env.reset()["observation"]
        history.append([obs] * frames)
    trackers = [MilestoneTracker(env) for env in envs]
    steps = envs[0].horizon
    bar = progress_bar(steps, "policy steps")
    for start in range(0, steps, execute):
        window = torch.stack([torch.stack(h[-frames:]) for h in history])
        noise = noise_scale * torch.randn(episodes, horizon, policy.config.action_dim)
        chunk = policy.action_norm.denormalize(policy.sample(policy.obs_norm.normalize(window), noise))
        for e, env in enumerate(envs):
            for k in range(min(execute, steps - start)):
                td = env.step(TensorDict({"action": chunk[e, k]}, batch_size=[]))
                history[e].append(td["next", "observation"])
                trackers[e].update(start + k + 1)
        bar.update(min(execute, steps - start))
    bar.close()
    return [t.first for t in trackers]


def summary(reached: list[dict[str, int]]) -> str:
    lines = []
    for name in MILESTONES:
        at = [r[name] for r in reached if name in r]
        when = f"median step {int(np.median(at))}" if at else "-"
        lines.append(f"  {name:22s} {len(at):3d} of {len(reached)}  {when}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python scripts/transport_milestones.py",
                                     description=__doc__.split("\n\n")[0])
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument("--checkpoint", help="a Transport base checkpoint")
    who.add_argument("--expert", action="store_true", help="the scripted expert instead")
    parser.add_argument("--episodes", type=int, default=10, help="episodes, >= 1 (default: 10)")
    parser.add_argument("--seed", type=int, default=0, help="episode e uses seed + e (default: 0)")
    parser.add_argument("--execute", type=int, default=8, help="K: actions executed per chunk (default: 8)")
    parser.add_argument("--noise-scale", type=float, default=1.0, help="initial noise scale (default: 1)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    torch.set_num_threads(1)
    if args.expert:
        reached = expert_episodes(args.episodes, args.seed)
        print(f"robomimic/transport, scripted expert, {args.episodes} episodes:")
    else:
        reached = policy_episodes(args.checkpoint, args.episodes, args.seed, args.execute, args.noise_scale)
        print(f"robomimic/transport, {args.checkpoint}, d = 0, K = {args.execute}, "
              f"noise scale {args.noise_scale}, {args.episodes} episodes:")
    print(summary(reached))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
