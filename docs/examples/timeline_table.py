"""Prints which chunk's action the executor runs at each step, for d = 0..K.

Chunk c is the answer to the c-th request (c = 0 at the reset); "c.j" is its action j.
A "*" marks a starved step (the last action repeated). With ``--true-delay D`` every
request really takes D steps and the rows are the estimate d_hat = 0..K the policy is
told instead (a ``ConstantDelay`` estimator).

Run: python docs/examples/timeline_table.py [--horizon 8 --execute 4 --steps 13] [--true-delay 2]
"""

from __future__ import annotations

import argparse

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, TransformedEnv

from rapac_rl.transforms import ConstantDelay, DelayedActionChunk


class Clock(EnvBase):
    """One env whose only observation is the time; it never ends."""

    def __init__(self):
        super().__init__(batch_size=torch.Size([]))
        self.observation_spec = Composite(observation=Unbounded((1,)))
        self.action_spec = Unbounded((1,))
        self.reward_spec = Unbounded((1,))
        self.done_spec = Composite(done=Categorical(2, (1,), dtype=torch.bool), terminated=Categorical(2, (1,), dtype=torch.bool))
        self.t = 0

    def _set_seed(self, seed):
        pass

    def _reset(self, tensordict):
        self.t = 0
        return TensorDict({"observation": torch.zeros(1), "done": torch.zeros(1, dtype=torch.bool),
                           "terminated": torch.zeros(1, dtype=torch.bool)})

    def _step(self, tensordict):
        self.t += 1
        return TensorDict({"observation": torch.full((1,), float(self.t)), "reward": torch.zeros(1),
                           "done": torch.zeros(1, dtype=torch.bool), "terminated": torch.zeros(1, dtype=torch.bool)})


def labelled_chunks(horizon: int):
    count = {"requests": 0}

    def policy(td: TensorDictBase) -> TensorDictBase:
        c = count["requests"]
        if td["request"].item():
            count["requests"] += 1
        return td.set("action_chunk", (100 * c + torch.arange(horizon, dtype=torch.float32)).unsqueeze(-1))

    return policy


def timeline(horizon: int, execute: int, delay: int, alignment: str, steps: int, estimate: int | None = None) -> list[str]:
    estimator = None if estimate is None else ConstantDelay(estimate)
    env = TransformedEnv(Clock(), DelayedActionChunk(horizon, execute, delay, alignment=alignment, estimator=estimator))
    data = env.rollout(steps, labelled_chunks(horizon))
    executed = data["next", "executed_action"].squeeze(-1).long().tolist()
    starved = torch.diff(data["next", "executor", "starved_steps"].squeeze(-1), prepend=torch.zeros(1, dtype=torch.long))
    return [f"{a // 100}.{a % 100}" + ("*" if s else "") for a, s in zip(executed, starved.tolist())]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--horizon", type=int, default=8)
    parser.add_argument("--execute", type=int, default=4)
    parser.add_argument("--steps", type=int, default=13)
    parser.add_argument("--true-delay", type=int, default=None,
                        help="every request takes this many steps; the rows are the estimates told to the policy")
    args = parser.parse_args()
    row = "d" if args.true_delay is None else "d_hat"
    for alignment in ("response", "request"):
        true = "" if args.true_delay is None else f", true delay d = {args.true_delay}"
        print(f"\nalignment={alignment!r}, H={args.horizon}, K={args.execute}{true} (requests at t = 0, {args.execute}, ...)\n")
        print(f"| {row} | " + " | ".join(f"t={t}" for t in range(args.steps)) + " |")
        print("|---" * (args.steps + 1) + "|")
        for d in range(args.execute + 1):
            if args.true_delay is None:
                cells = timeline(args.horizon, args.execute, d, alignment, args.steps)
            else:
                cells = timeline(args.horizon, args.execute, args.true_delay, alignment, args.steps, estimate=d)
            print(f"| {d} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
