"""Executor overhead: DelayedActionChunk + ChunkActor against torchrl's MultiStepActorWrapper.

All measurements run in one process, interleaved, with the same chunk policy on both sides.

On a cost-free env (64 point masses, a few tensor ops per step), the policy a linear layer:

  (a) DelayedActionChunk(d=0, alignment="request") + ChunkActor
  (b) InitTracker + MultiStepActorWrapper(n_steps=H, replan_interval=K)
  (c) as (a) at d=3 with alignment="response"
  (f) a transform with the executor's specs and entries but no logic (the floor of (a))
  (a) and (b) again with a flow-sized chunk policy (5 passes of a 4 x 256 MLP)
  the executor alone: env.step with a fixed chunk, against the bare env's step.

On the project's own env, make_env("kinetix/cartpole_thrust", num_envs=64), the policy a
linear chunk head on its observation, rollouts with break_when_any_done=False: episodes end
on contact or after 256 steps, so copies reset at different steps (resets are part of the
timing) and from then on some copy requests a chunk at most steps:

  (a) and (b) as above;
  (a') as (a) with ChunkActor(whole_batch=True): the linear head on all 64 copies whenever any
  requests, instead of indexing the requesting ones (which (b) does as well);
  and the cost of one copy's reset (SceneBatch.reset restarts the space in place) against
  building the copy's space anew (builder.build_space), which resets did before.

Times are this process's CPU time (time.process_time, torch on one thread), so that other
work on a shared machine slows both sides alike; the best of the interleaved repeats is kept.

Run: python benchmarks/executor_overhead.py [--envs 64 --steps 500 --kinetix-steps 512 --repeats 5]
"""

from __future__ import annotations

import argparse
import gc
import time

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, InitTracker, TransformedEnv
from torchrl.envs.utils import step_mdp
from torchrl.modules import MultiStepActorWrapper

from rapac_rl.envs import make_env
from rapac_rl.envs.kinetix.builder import build_space
from rapac_rl.policies import ChunkActor
from rapac_rl.transforms import DelayedActionChunk

KINETIX_LEVEL = "cartpole_thrust"
clock = time.process_time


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


def chunk_policy(horizon: int, width: int = 0, layers: int = 4, passes: int = 5, obs_dim: int = 4,
                 action_dim: int = 2) -> TensorDictModule:
    """A linear chunk head (``width=0``), or an MLP of ``layers`` x ``width`` run ``passes`` times."""
    torch.manual_seed(0)
    if width == 0:
        net = torch.nn.Sequential(torch.nn.Linear(obs_dim, horizon * action_dim), torch.nn.Tanh(),
                                  torch.nn.Unflatten(-1, (horizon, action_dim)))
    else:
        net = IntegratedMLP(horizon, width, layers, passes)
    return TensorDictModule(net, in_keys=["observation"], out_keys=["action_chunk"])


class EntriesOnly(DelayedActionChunk):
    """The executor's specs and entries with none of its logic: it runs chunk[0] every step.

    It measures what carrying the executor's declared entries through torchrl costs.
    """

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        return tensordict.set("action", tensordict.get("action_chunk")[..., 0, :])


def rollout_rate(env: EnvBase, policy, steps: int) -> tuple[float, int]:
    """Env-steps per CPU second of one rollout, and how many episodes ended in it."""
    env.set_seed(0)
    gc.collect()  # garbage of earlier runs is not this run's cost
    with torch.no_grad():
        start = clock()
        rollout = env.rollout(steps, policy, break_when_any_done=False)
        elapsed = clock() - start
    return steps * env.batch_size.numel() / elapsed, int(rollout["next", "done"].sum())


def reset_cost_us(env: EnvBase, repeats: int = 20) -> tuple[float, float]:
    """CPU microseconds to reset one Kinetix copy: ``SceneBatch.reset``, and a new ``build_space``.

    Building includes freeing the spaces built, as resets that built spaces paid it in the end.
    """
    sim = sim_of(env)
    gc.collect()
    start = clock()
    for _ in range(repeats):
        sim.reset()
    restart = (clock() - start) / (repeats * sim.num_envs)
    gc.collect()
    start = clock()
    for _ in range(repeats):
        built = [build_space(sim.plan, sim.contacts[i]) for i in range(sim.num_envs)]
        del built
        gc.collect()
    build = (clock() - start) / (repeats * sim.num_envs)
    return 1e6 * restart, 1e6 * build


def sim_of(env: EnvBase):
    """The ``SceneBatch`` under a transformed Kinetix env."""
    return env.base_env.sim


def step_rate(env: EnvBase, action: tuple[str, torch.Tensor], steps: int) -> float:
    td = env.reset()
    key, value = action
    gc.collect()
    start = clock()
    for _ in range(steps):
        td.set(key, value)
        td = step_mdp(env.step(td), exclude_action=False)
    elapsed = clock() - start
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
    parser.add_argument("--kinetix-steps", type=int, default=512,
                        help=f"control steps per Kinetix ({KINETIX_LEVEL}) rollout, 0 to skip that case (default: %(default)s)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    H, K, n = args.horizon, args.execute, args.envs

    def delayed(d: int, alignment: str, base: EnvBase | None = None) -> EnvBase:
        return TransformedEnv(PointMasses(n) if base is None else base, DelayedActionChunk(H, K, d, alignment=alignment))

    def synchronous(policy, base: EnvBase | None = None) -> tuple[EnvBase, MultiStepActorWrapper]:
        env = TransformedEnv(PointMasses(n) if base is None else base, InitTracker())
        return env, MultiStepActorWrapper(policy, n_steps=H, replan_interval=K)

    def kinetix() -> EnvBase:
        return make_env(f"kinetix/{KINETIX_LEVEL}", num_envs=n)

    w = args.heavy_width
    cases = {
        "a": (delayed(0, "request"), ChunkActor(chunk_policy(H))),
        "b": synchronous(chunk_policy(H)),
        "c": (delayed(3, "response"), ChunkActor(chunk_policy(H))),
        "floor": (TransformedEnv(PointMasses(n), EntriesOnly(H, K, 0)), chunk_policy(H)),
        "a_heavy": (delayed(0, "request"), ChunkActor(chunk_policy(H, w))),
        "b_heavy": synchronous(chunk_policy(H, w)),
    }
    kinetix_cases = {}
    if args.kinetix_steps:
        probe = kinetix()
        head = dict(obs_dim=probe.observation_spec["observation"].shape[-1], action_dim=probe.action_spec.shape[-1])
        kinetix_cases = {
            "kinetix_a": (delayed(0, "request", kinetix()), ChunkActor(chunk_policy(H, **head))),
            "kinetix_a_whole": (delayed(0, "request", kinetix()), ChunkActor(chunk_policy(H, **head), whole_batch=True)),
            "kinetix_b": synchronous(chunk_policy(H, **head), kinetix()),
        }
    steppers = {
        "bare": (PointMasses(n), ("action", torch.zeros(n, 2))),
        "executor": (delayed(3, "response"), ("action_chunk", torch.zeros(n, H, 2))),
    }
    best = {k: 0.0 for k in [*cases, *kinetix_cases, *steppers]}
    episodes = {}
    for _ in range(args.repeats):
        for key, (env, policy) in cases.items():
            best[key] = max(best[key], rollout_rate(env, policy, args.steps)[0])
        for key, (env, policy) in kinetix_cases.items():
            rate, episodes[key] = rollout_rate(env, policy, args.kinetix_steps)
            best[key] = max(best[key], rate)
        for key, (env, action) in steppers.items():
            best[key] = max(best[key], step_rate(env, action, args.steps))
    if kinetix_cases:
        resets = reset_cost_us(kinetix_cases["kinetix_a"][0])

    print(f"{n} envs, H={H}, K={K}, {args.steps} steps, best of {args.repeats} interleaved runs (env-steps per CPU second)")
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
    if kinetix_cases:
        print(f"kinetix/{KINETIX_LEVEL}, {args.kinetix_steps} steps per rollout, resets included "
              f"({episodes['kinetix_a']} and {episodes['kinetix_b']} episodes ended in the last runs of (a) and (b)):")
        print(f"(a) DelayedActionChunk d=0 request + ChunkActor : {best['kinetix_a']:10.0f}")
        print(f"(b) MultiStepActorWrapper(replan_interval=K)     : {best['kinetix_b']:10.0f}")
        print(f"    ratio (a)/(b)                                : {best['kinetix_a'] / best['kinetix_b']:10.3f}")
        print(f"(a') as (a), ChunkActor(whole_batch=True)        : {best['kinetix_a_whole']:10.0f}")
        print(f"    ratio (a')/(b)                               : {best['kinetix_a_whole'] / best['kinetix_b']:10.3f}   (target >= 0.9)")
        print(f"reset of one copy (SceneBatch.reset, in place)   : {resets[0]:10.1f} us")
        print(f"building the copy's space anew (build_space)     : {resets[1]:10.1f} us   "
              f"({resets[1] / resets[0]:.0f}x the reset)")


if __name__ == "__main__":
    main()
