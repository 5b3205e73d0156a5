"""One episode of a Kinetix env driven by the MPPI expert, delay-free or on stale states.

The execution follows the project's timeline (docs/DESIGN): requests at t = 0, s, 2s, ...;
the first is served at once; a later one plans from the state at its request time t, and
its chunk replaces the action queue at t + d, dropping the d entries that elapsed
(request alignment, as a naive delayed policy would). Delay 0 with interval 1 is plain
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

import numpy as np
import torch
from tensordict import TensorDict

from rapac_rl.envs.kinetix import KinetixEnv

from .mppi import MPPIExpert


def episode_seed(seed: int, episode: int) -> int:
    """The seed of episode ``episode`` of a run seeded ``seed`` (independent of order)."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


@dataclass
class Episode:
    """Outcome of one episode; ``records`` (per step, numpy) only when recording."""

    success: bool
    steps: int
    records: dict[str, np.ndarray] = field(default_factory=dict)


def run_episode(env: KinetixEnv, expert: MPPIExpert, seed: int, delay: int = 0,
                interval: int = 1, committed: bool = False, record: bool = False,
                max_steps: int | None = None) -> Episode:
    """Resets copy 0 of ``env`` (a one-copy env) and runs the expert to the episode's end.

    Args:
        env: the real env, ``num_envs == 1``; its action noise is seeded with ``seed``.
        expert: the planner (re-seeded with ``seed`` and reset).
        seed: the episode's seed (see :func:`episode_seed`).
        delay: d, control steps between a request and its chunk's arrival.
        interval: s, control steps between requests (``delay <= interval``).
        committed: the planner knows the d queued actions that will run first (a
            delay-aware expert) instead of planning as if its chunk started at once.
        record: keep per step the observation, the executed action (``action``: the
            env's ``applied_action``, after noise and clipping), the planner's
            ``planned_action``, reward, done and success.
        max_steps: stop earlier than the env's own limit.
    """
    if not 0 <= delay <= interval:
        raise ValueError(f"need 0 <= delay <= interval, got delay={delay}, interval={interval}")
    env.set_seed(seed)
    expert.rng = np.random.default_rng(seed)
    expert.reset()
    td = env.reset()
    queue = expert.plan(0, shift=0)
    incoming, arrival = None, -1
    rows: dict[str, list] = {k: [] for k in ("observation", "action", "planned_action", "reward",
                                            "done", "success")}
    limit = env.max_steps if max_steps is None else min(max_steps, env.max_steps)
    success, t = False, 0
    while t < limit:
        if t > 0 and t % interval == 0:
            chunk = expert.plan(0, shift=interval, committed=queue[:delay] if committed else None)
            incoming, arrival = chunk[delay:], t + delay
        if t == arrival:
            queue = incoming
        action, queue = queue[0], queue[1:] if len(queue) > 1 else queue
        td["action"] = torch.as_tensor(action, dtype=torch.float32).reshape(1, -1)
        nxt = env.step(td)["next"]
        done = bool(nxt["done"])
        success = bool(nxt["success"])
        if record:
            rows["observation"].append(td["observation"][0].numpy())
            rows["action"].append(nxt["applied_action"][0].numpy())
            rows["planned_action"].append(action.astype(np.float32))
            rows["reward"].append(float(nxt["reward"]))
            rows["done"].append(done)
            rows["success"].append(success)
        t += 1
        if done:
            break
        td = TensorDict({"observation": nxt["observation"]}, batch_size=env.batch_size)
    records = {k: np.asarray(v) for k, v in rows.items()} if record else {}
    return Episode(success=success, steps=t, records=records)


__all__ = ["Episode", "run_episode", "episode_seed"]
