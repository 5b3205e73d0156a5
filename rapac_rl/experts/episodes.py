"""One episode of a Kinetix env driven by a planner (the MPPI expert), delay-free or on stale states.

The timeline is the executor's: the env runs inside a
:class:`~rapac_rl.transforms.DelayedActionChunk` with ``execute = interval`` and a fixed
``delay``, request alignment (as a naive delayed policy), and the planner's horizon as the
chunk length. Requests come at t = 0, s, 2s, ...; the first is served at once; a later one
plans from the state at its request time t, and its chunk replaces the action queue at
t + d, dropping the d entries that elapsed. Delay 0 with interval 1 is plain
receding-horizon control (re-plan every step, execute the first action).

Example:
    >>> from rapac_rl.envs.kinetix import make_kinetix_env
    >>> from rapac_rl.experts import MPPIExpert, expert_config, run_episode
    >>> env = make_kinetix_env("cartpole_thrust", seed=0)
    >>> expert = MPPIExpert(env, expert_config("cartpole_thrust", samples=8, horizon=8))
    >>> episode = run_episode(env, expert, seed=0, max_steps=5, record=True)
    >>> episode.steps, episode.records["observation"].shape
    (5, (5, 108))
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv

from rapac_rl.envs.kinetix import KinetixEnv
from rapac_rl.transforms import DelayedActionChunk


class Planner(Protocol):
    """What :func:`run_episode` drives: :class:`~rapac_rl.experts.MPPIExpert`, or a record's replay
    (:class:`~rapac_rl.data.demo_records.RecordedActions`)."""

    horizon: int  #: the length of the chunks it plans
    rng: np.random.Generator

    def reset(self) -> None: ...

    def plan(self, env_index: int = 0, shift: int = 0, committed: np.ndarray | None = None) -> np.ndarray: ...


def episode_seed(seed: int, episode: int) -> int:
    """The seed of episode ``episode`` of a run seeded ``seed`` (independent of order)."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


@dataclass
class Episode:
    """Outcome of one episode; ``records`` (per step, numpy) only when recording."""

    success: bool
    steps: int
    records: dict[str, np.ndarray] = field(default_factory=dict)


class PlannerPolicy:
    """The executor's policy for a planner on copy 0: a chunk of ``horizon`` actions at every request.

    The planner plans from the env's state at the request; its warm start shifts by the
    steps since its last plan (0 at an episode's first request, ``interval`` after), and
    with ``committed`` it is told the executor's pending actions, the ones that will run
    while its chunk is in flight.
    """

    def __init__(self, planner: Planner, interval: int, committed: bool = False) -> None:
        self.planner, self.interval, self.committed = planner, interval, committed

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        if not td["request"].any():
            return td
        shift = 0 if int(td["executor", "step"]) == 0 else self.interval
        delay = int(td["pending", "delay"])
        pending = td["pending", "actions"][0, :delay].numpy().astype(np.float64) if self.committed and delay else None
        chunk = np.asarray(self.planner.plan(0, shift=shift, committed=pending))[:self.planner.horizon]
        chunk = np.concatenate([chunk, np.repeat(chunk[-1:], self.planner.horizon - len(chunk), axis=0)])
        return td.set("action_chunk", torch.as_tensor(chunk, dtype=torch.float32)[None])


def run_episode(env: KinetixEnv, expert: Planner, seed: int, delay: int = 0,
                interval: int = 1, committed: bool = False, record: bool = False,
                max_steps: int | None = None) -> Episode:
    """Resets copy 0 of ``env`` (a one-copy env) and runs the expert to the episode's end.

    Args:
        env: the real env, ``num_envs == 1``; its action noise is seeded with ``seed``.
        expert: the planner (re-seeded with ``seed`` and reset).
        seed: the episode's seed (see :func:`episode_seed`).
        delay: d, control steps between a request and its chunk's arrival.
        interval: s, control steps between requests (``delay <= interval``).
        committed: the planner knows the d pending actions that will run first (a
            delay-aware expert) instead of planning as if its chunk started at once.
        record: keep per step the observation, the executed action (``action``: the
            env's ``applied_action``, after noise and clipping), the planner's
            ``planned_action`` (the executor's ``executed_action``), reward, done and success.
        max_steps: stop earlier than the env's own limit.
    """
    if not 0 <= delay <= interval:
        raise ValueError(f"need 0 <= delay <= interval, got delay={delay}, interval={interval}")
    executor = DelayedActionChunk(expert.horizon, interval, delay=delay, alignment="request")
    delayed = TransformedEnv(env, executor)
    env.set_seed(seed)
    expert.rng = np.random.default_rng(seed)
    expert.reset()
    limit = env.max_steps if max_steps is None else min(max_steps, env.max_steps)
    rollout = delayed.rollout(limit, PlannerPolicy(expert, interval, committed))[0]
    success = bool(rollout["next", "success"][-1])
    return Episode(success=success, steps=len(rollout), records=rollout_records(rollout) if record else {})


def rollout_records(rollout: TensorDictBase) -> dict[str, np.ndarray]:
    """Per-step records of one copy's executor rollout ``[steps]``: the observation, the executed
    ``action`` (the env's ``applied_action``), the ``planned_action`` (the executor's
    ``executed_action``), reward, done and success."""
    nxt = rollout["next"]
    return {"observation": rollout["observation"].numpy(), "action": nxt["applied_action"].numpy(),
            "planned_action": nxt["executed_action"].numpy(),
            "reward": nxt["reward"][:, 0].numpy().astype(np.float64),
            "done": nxt["done"][:, 0].numpy(), "success": nxt["success"][:, 0].numpy()}


__all__ = ["Episode", "Planner", "PlannerPolicy", "run_episode", "episode_seed", "rollout_records"]
