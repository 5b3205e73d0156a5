"""Compose DelayedActionChunk with a gymnasium env through torchrl's GymEnv.

A chunking policy (here: a scripted swing-up planner) runs only when the executor
requests a chunk; every chunk arrives 3 control steps late, while the queued actions keep
running. Response alignment with a pending-aware planner against Naive execution.

Run: python docs/examples/pendulum_delayed.py
"""

from __future__ import annotations

from torchrl.envs import Compose, GymEnv, TransformedEnv

from rapac_rl.policies import ChunkActor
from rapac_rl.policies.scripted import PendulumChunkPlanner
from rapac_rl.transforms import ActionNoise, DelayedActionChunk


def final_upright(pending_aware: bool, alignment: str, delay: int = 3, seed: int = 0) -> float:
    env = TransformedEnv(
        GymEnv("Pendulum-v1"),
        Compose(ActionNoise(std=0.3), DelayedActionChunk(horizon=8, execute=4, delay=delay, alignment=alignment)),
    )
    env.set_seed(seed)
    actor = ChunkActor(PendulumChunkPlanner(horizon=8, pending_aware=pending_aware))
    rollout = env.rollout(200, actor)
    print(
        f"requests: {int(rollout['request'].sum())}, delays: {rollout['pending', 'delay'][rollout['request']].tolist()[:6]}..., "
        f"starved steps: {int(rollout['next', 'executor', 'starved_steps'][-1])}"
    )
    return float(rollout["next", "observation"][-1, 0])  # cos(theta): 1 is upright


if __name__ == "__main__":
    print("naive (request-aligned, pending-blind): final cos(theta) =", round(final_upright(False, "request"), 3))
    print("pending-aware (response-aligned):       final cos(theta) =", round(final_upright(True, "response"), 3))
