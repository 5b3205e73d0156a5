"""DAgger episodes: a learned chunk policy drives a Kinetix env and the expert labels every state it reaches.

Behaviour cloning learns from the states the expert's own episodes visit; the learner drifts to
others. Here the learner's chunks run (a chunk of H actions at every K-th step, no delay, the
base's delay-free rollout) while the expert plans from every state the episode reaches,
warm-started from its plan of the step before, as when it records demonstrations; its first
planned action is that state's label. The episode is stored as a demonstration
(:mod:`rapac_rl.data.demos`) whose ``planned_action`` is the label and whose ``given_action`` is
what the env was given (the learner's action, before the env's action noise), so it replays
without the learner or the expert, and trains with ``--action-key planned_action`` beside the
expert's own demonstrations (``python -m rapac_rl.train base --demos DEMOS,DAGGER``).

Example:
    >>> import torch
    >>> from rapac_rl.envs.kinetix import make_kinetix_env
    >>> from rapac_rl.experts import MPPIExpert, expert_config
    >>> from rapac_rl.policies import FlowActor, FlowMixerConfig, FlowPolicy
    >>> env = make_kinetix_env("cartpole_thrust", seed=0)
    >>> expert = MPPIExpert(env, expert_config("cartpole_thrust", samples=8, horizon=8))
    >>> learner = FlowActor(FlowPolicy(FlowMixerConfig(obs_dim=108, action_dim=6)), generator=torch.Generator())
    >>> episode = run_dagger_episode(env, expert, learner, seed=0, execute=4, max_steps=6)
    >>> episode.records["planned_action"].shape, episode.records["given_action"].shape
    ((6, 6), (6, 6))
"""

from __future__ import annotations

import numpy as np
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from rapac_rl.envs.kinetix import KinetixEnv
from rapac_rl.policies import ChunkActor

from .episodes import Episode, Planner, rollout_records
from .teacher import learner_rollout


class LabellingPolicy:
    """The executor's policy of a DAgger episode on copy 0: the learner's chunks at requests, and
    at every step the planner's first action from the current state, kept in ``labels``."""

    def __init__(self, learner: TensorDictModuleBase, planner: Planner) -> None:
        self.learner, self.planner, self.labels = ChunkActor(learner), planner, []

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        shift = 0 if int(td["executor", "step"]) == 0 else 1
        self.labels.append(np.asarray(self.planner.plan(0, shift=shift))[0])
        return self.learner(td)


def run_dagger_episode(env: KinetixEnv, expert: Planner, learner, seed: int, execute: int,
                       max_steps: int | None = None) -> Episode:
    """Resets copy 0 of ``env`` (a one-copy env) and runs ``learner`` to the episode's end, ``expert`` labelling.

    Args:
        env: the real env, ``num_envs == 1``; its action noise is seeded with ``seed``.
        expert: the labelling planner (re-seeded with ``seed`` and reset).
        learner: a :class:`~rapac_rl.policies.GeneratorActor` of one observation frame; its
            ``generator`` is re-seeded with ``seed``.
        seed: the episode's seed (see :func:`~rapac_rl.experts.episodes.episode_seed`).
        execute: K, control steps between the learner's requests.
        max_steps: stop earlier than the env's own limit.

    Returns:
        The episode, its records as :func:`~rapac_rl.experts.run_episode`'s with ``planned_action``
        the expert's labels and ``given_action`` the learner's actions.
    """
    expert.rng = np.random.default_rng(seed)
    expert.reset()
    policy = LabellingPolicy(learner, expert)
    rollout = learner_rollout(env, learner, seed, execute, max_steps, policy=policy)
    records = rollout_records(rollout)
    records["given_action"] = records["planned_action"]
    records["planned_action"] = np.stack(policy.labels).astype(np.float32)
    return Episode(success=bool(records["success"][-1]), steps=len(rollout), records=records)


__all__ = ["LabellingPolicy", "run_dagger_episode"]
