"""Teacher episodes: a trained base policy, sampled deterministically, records demonstrations of its own.

The MPPI expert's action at a state follows from its previous plan (its warm start) far more
than from the state, so a base cloned from its episodes learns a wide distribution of plans, and
each chunk sampled from N(0, I) draws a new one (docs/results/kinetix.md, "grasp_easy, seed 0,
on the 32,000-step base"). The same base sampled from zero noise, one action per chunk, is a
function of the observation alone. Run as a teacher, its episodes are demonstrations whose every
label the state determines: its own action before the env's action noise (``planned_action``;
``action`` is what the env applied). A base cloned from them learns one plan per state.

Example:
    >>> import torch
    >>> from rapac_rl.envs.kinetix import make_kinetix_env
    >>> from rapac_rl.policies import FlowActor, FlowMixerConfig, FlowPolicy
    >>> env = make_kinetix_env("cartpole_thrust", seed=0)
    >>> teacher = FlowActor(FlowPolicy(FlowMixerConfig(obs_dim=108, action_dim=6)), noise_scale=0.0,
    ...                     generator=torch.Generator())
    >>> episode = run_teacher_episode(env, teacher, seed=0, max_steps=6)
    >>> episode.records["planned_action"].shape, episode.records["action"].shape
    ((6, 6), (6, 6))
"""

from __future__ import annotations

from typing import Callable

from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv

from rapac_rl.envs.kinetix import KinetixEnv
from rapac_rl.policies import ChunkActor
from rapac_rl.transforms import DelayedActionChunk

from .episodes import Episode, rollout_records


def learner_rollout(env: KinetixEnv, learner, seed: int, execute: int, max_steps: int | None = None,
                    policy: Callable[[TensorDictBase], TensorDictBase] | None = None) -> TensorDictBase:
    """Resets copy 0 of ``env`` (a one-copy env) and runs ``learner``'s chunks delay-free to the episode's end.

    Args:
        env: the real env, ``num_envs == 1``; its action noise is seeded with ``seed``.
        learner: a :class:`~rapac_rl.policies.GeneratorActor` of one observation frame; its
            ``generator`` is re-seeded with ``seed``.
        seed: the episode's seed (see :func:`~rapac_rl.experts.episodes.episode_seed`).
        execute: K, control steps between the learner's requests.
        max_steps: stop earlier than the env's own limit.
        policy: what the executor calls at every step (default: the learner at its requests).

    Returns:
        The rollout of copy 0, ``[steps]``.
    """
    if learner.policy.obs_horizon != 1:
        raise ValueError(f"the learner reads {learner.policy.obs_horizon} observation frames; "
                         "episodes driven by a learner run single-frame learners only")
    executor = DelayedActionChunk(learner.policy.config.horizon, execute, delay=0, alignment="request")
    env.set_seed(seed)
    learner.generator.manual_seed(seed)
    limit = env.max_steps if max_steps is None else min(max_steps, env.max_steps)
    return TransformedEnv(env, executor).rollout(limit, policy or ChunkActor(learner))[0]


def run_teacher_episode(env: KinetixEnv, teacher, seed: int, execute: int = 1,
                        max_steps: int | None = None) -> Episode:
    """One demonstration episode of ``teacher``: its chunks run delay-free, a new one every ``execute`` steps.

    Args:
        env: the real env, ``num_envs == 1``; its action noise is seeded with ``seed``.
        teacher: a base actor (:func:`~rapac_rl.methods.registry.load_actor`), deterministic
            when sampled from zero noise (``noise_scale=0``).
        seed: the episode's seed (see :func:`~rapac_rl.experts.episodes.episode_seed`).
        execute: K, control steps between the teacher's requests; 1 makes every label a
            function of the state it was given at.
        max_steps: stop earlier than the env's own limit.

    Returns:
        The episode, its records as :func:`~rapac_rl.experts.run_episode`'s, ``planned_action``
        the teacher's actions.
    """
    rollout = learner_rollout(env, teacher, seed, execute, max_steps)
    return Episode(success=bool(rollout["next", "success"][-1]), steps=len(rollout), records=rollout_records(rollout))


__all__ = ["learner_rollout", "run_teacher_episode"]
