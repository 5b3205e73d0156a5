"""Executor overhead: DelayedActionChunk + ChunkActor against torchrl's MultiStepActorWrapper.

All measurements run in one process, interleaved, on the same batched env (64 point
masses, a few tensor ops per step) and the same chunk policy (a linear layer):

  (a) DelayedActionChunk(d=0, alignment="request") + ChunkActor
  (b) InitTracker + MultiStepActorWrapper(n_steps=H, replan_interval=K)
  (c) as (a) at d=3 with alignment="response"
  (f) a transform with the executor's specs and entries but no logic (the floor of (a))
  (a) and (b) again with a flow-sized chunk policy (5 passes of a 4 x 256 MLP)
  the executor alone: env.step with a fixed chunk, against the bare env's step.

Run: python benchmarks/executor_overhead.py [--envs 64 --steps 500 --repeats 5]
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, InitTracker, TransformedEnv
from torchrl.envs.utils import step_mdp
from torchrl.modules import MultiStepActorWrapper

from rapac_rl.policies import ChunkActor
from rapac_rl.transforms import DelayedActionChunk


class PointMasses(EnvBase):
    """A batch of 2-D point masses pushed by the action; episodes never end."""

    def __init__(self, num_envs: int):
        super().__init__(batch_size=torch.Size([num_envs]))
        n = (num_envs,)
        self.observation_spec = Composite(observation=Unbounded((*n, 4)), shape=n)
        self.action_spec = Bounded(-1.0, 1.0, (*n, 2))
        self.reward_spec = Unbounded((*n, 1))
        self.done_spec = Composite(
            done=Categorical(2, (*n, 1), dtype=torch.bool),
            terminated=Categorical(2, (*n, 1), dtype=torch.bool),
            truncated=Categorical(2, (*n, 1), dtype=torch.bool),
            shape=n,
        )

    def _set_seed(self, seed: int | None) -> None:
        torch.manual_seed(seed)

    def _reset(self, tensordict: TensorDictBase | None) -> TensorDictBase:
        false = torch.zeros(*self.batch_size, 1, dtype=torch.bool)
        return TensorDict(
            {"observation": torch.randn(*self.batch_size, 4), "done": false, "terminated": false.clone(), "truncated": false.clone()},
            self.batch_size,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = tensordict["observation"]
        velocity = obs[..., 2:] + 0.05 * tensordict["action"]
        obs = torch.cat([obs[..., :2] + 0.05 * velocity, velocity], -1)
        false = torch.zeros(*self.batch_size, 1, dtype=torch.bool)
        return TensorDict(
            {"observation": obs, "reward": -obs[..., :2].norm(dim=-1, keepdim=True), "done": false,
             "terminated": false.clone(), "truncated": false.clone()},
            self.batch_size,
        )


class IntegratedMLP(torch.nn.Module):
    """A stand-in for a flow policy's cost: ``passes`` forward passes of an MLP per chunk."""

    def __init__(self, horizon: int, width: int, layers: int, passes: int):
        super().__init__()
        sizes = [4 + horizon * 2, *[width] * layers, horizon * 2]
        self.net = torch.nn.Sequential(
            *[m for a, b in zip(sizes, sizes[1:]) for m in (torch.nn.Linear(a, b), torch.nn.Mish())][:-1]
        )
        self.horizon, self.passes = horizon, passes

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        x = torch.zeros(*observation.shape[:-1], self.horizon * 2)
        for _ in range(self.passes):
            x = x + self.net(torch.cat([observation, x], -1)) / self.passes
        return torch.tanh(x).unflatten(-1, (self.horizon, 2))


def chunk_policy(horizon: int, width: int = 0, layers: int = 4, passes: int = 5) -> TensorDictModule:
    """A linear chunk head (``width=0``), or an MLP of ``layers`` x ``width`` run ``passes`` times."""
    torch.manual_seed(0)
    if width == 0:
        net = torch.nn.Sequential(torch.nn.Linear(4, horizon * 2), torch.nn.Tanh(), torch.nn.Unflatten(-1, (horizon, 2)))
    else:
        net = IntegratedMLP(horizon, width, layers, passes)
    return TensorDictModule(net, in_keys=["observation"], out_keys=["action_chunk"])


class EntriesOnly(DelayedActionChunk):
    """The executor's specs and entries with none of its logic: it runs chunk[0] every step.

    It measures what carrying the executor's declared entries through torchrl costs.
    """

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        return tensordict.set("action", tensordict.get("action_chunk")[..., 0, :])


def rollout_rate(env: EnvBase, policy, steps: int) -> float:
    env.set_seed(0)
    with torch.no_grad():
        start = time.perf_counter()
        env.rollout(steps, policy, break_when_any_done=False)
        elapsed = time.perf_counter() - start
    return steps * env.batch_size.numel() / elapsed


def step_rate(env: EnvBase, action: tuple[str, torch.Tensor], steps: int) -> float:
    td = env.reset()
    key, value = action
    start = time.perf_counter()
    for _ in range(steps):
        td.set(key, value)
        td = step_mdp(env.step(td), exclude_action=False)
    elapsed = time.perf_counter() - start
    return steps * env.batch_size.numel() / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=64, help="batched envs (default: %(default)s)")
    parser.add_argument("--steps", type=int, default=500, help="control steps per measurement (default: %(default)s)")
    parser.add_argument("--horizon", type=int, default=8, help="H (default: %(default)s)")
    parser.add_argument("--execute", type=int, default=4, help="K (default: %(default)s)")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repeats; the best is kept (default: %(default)s)")
    parser.add_argument("--heavy-width", type=int, default=256,
                        help="width of the flow-sized policy of the second comparison (5 passes of a 4-layer MLP; default: %(default)s)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    H, K, n = args.horizon, args.execute, args.envs

    def delayed(d: int, alignment: str) -> EnvBase:
        return TransformedEnv(PointMasses(n), DelayedActionChunk(H, K, d, alignment=alignment))

    def synchronous(policy) -> tuple[EnvBase, MultiStepActorWrapper]:
        return TransformedEnv(PointMasses(n), InitTracker()), MultiStepActorWrapper(policy, n_steps=H, replan_interval=K)

    w = args.heavy_width
    cases = {
        "a": (delayed(0, "request"), ChunkActor(chunk_policy(H))),
        "b": synchronous(chunk_policy(H)),
        "c": (delayed(3, "response"), ChunkActor(chunk_policy(H))),
        "floor": (TransformedEnv(PointMasses(n), EntriesOnly(H, K, 0)), chunk_policy(H)),
        "a_heavy": (delayed(0, "request"), ChunkActor(chunk_policy(H, w))),
        "b_heavy": synchronous(chunk_policy(H, w)),
    }
    steppers = {
        "bare": (PointMasses(n), ("action", torch.zeros(n, 2))),
        "executor": (delayed(3, "response"), ("action_chunk", torch.zeros(n, H, 2))),
    }
    best = {k: 0.0 for k in [*cases, *steppers]}
    for _ in range(args.repeats):
        for key, (env, policy) in cases.items():
            best[key] = max(best[key], rollout_rate(env, policy, args.steps))
        for key, (env, action) in steppers.items():
            best[key] = max(best[key], step_rate(env, action, args.steps))

    print(f"{n} envs, H={H}, K={K}, {args.steps} steps, best of {args.repeats} interleaved runs (env-steps/s)")
    print(f"(a) DelayedActionChunk d=0 request + ChunkActor : {best['a']:10.0f}")
    print(f"(b) MultiStepActorWrapper(replan_interval=K)     : {best['b']:10.0f}")
    print(f"    ratio (a)/(b)                                : {best['a'] / best['b']:10.3f}   (target >= 0.9)")
    print(f"(c) DelayedActionChunk d=3 response + ChunkActor : {best['c']:10.0f}")
    print(f"    ratio (c)/(b)                                : {best['c'] / best['b']:10.3f}")
    print(f"(f) the executor's entries alone, no logic     : {best['floor']:10.0f}")
    print(f"    ratio (f)/(b)                                : {best['floor'] / best['b']:10.3f}   (the floor of (a)/(b))")
    print(f"with a flow-sized policy (5 passes of a 4 x {w} MLP per chunk):")
    print(f"(a) DelayedActionChunk d=0 request + ChunkActor : {best['a_heavy']:10.0f}")
    print(f"(b) MultiStepActorWrapper(replan_interval=K)     : {best['b_heavy']:10.0f}")
    print(f"    ratio (a)/(b)                                : {best['a_heavy'] / best['b_heavy']:10.3f}")
    us_bare = 1e6 * n / best["bare"]
    us_exec = 1e6 * n / best["executor"]
    print(f"bare env.step                                    : {us_bare:10.1f} us per batched step")
    print(f"env.step through the executor (d=3)              : {us_exec:10.1f} us per batched step")
    print(f"    executor alone                               : {us_exec - us_bare:10.1f} us per batched step "
          f"({(us_exec - us_bare) / n:.2f} us per env-step)")


if __name__ == "__main__":
    main()
