"""A2C2: the frozen base's chunks plus a per-step residual correction head inside the executor.

``python -m rapac_rl.train a2c2 --base BASE`` fits the head (:class:`~rapac_rl.baselines.A2C2Head`)
to the residuals between the demonstrations and base chunks sampled at ``--noise-scale``;
at evaluation the head runs as a transform before the executor
(:class:`~rapac_rl.baselines.A2C2Correction`).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from rapac_rl.methods.naive import LEARNED_TASKS
from rapac_rl.methods.registry import TRAINING_DATA, Job, Method, MethodContext, Training, frozen_base, \
    load_checkpoint, register

if TYPE_CHECKING:
    from rapac_rl.baselines.a2c2 import A2C2Actor
    from rapac_rl.cli.train import TrainConfig
    from rapac_rl.policies.generator_actor import ChunkGenerator


def a2c2_job(config: TrainConfig, demos, generator) -> Job:
    """The head on the frozen ``config.base``, on per-step samples of base chunks (noise scale ``config.noise_scale``)."""
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    from rapac_rl.baselines import A2C2Actor, A2C2Config, A2C2Head, a2c2_samples

    policy = frozen_base(config)
    c = policy.config
    actor = A2C2Actor(policy, A2C2Head(A2C2Config(obs_dim=c.obs_dim, action_dim=c.action_dim, horizon=c.horizon)))
    samples = a2c2_samples(demos, policy, generator, noise_scale=config.noise_scale)
    buffer = ReplayBuffer(storage=LazyTensorStorage(samples.shape[0]), batch_size=config.batch_size,
                          generator=generator)
    buffer.extend(samples)
    print(f"a2c2: head of {sum(p.numel() for p in actor.head.parameters()):,} parameters, "
          f"{samples.shape[0]:,} per-step samples from base chunks (noise scale {config.noise_scale}) on the demos")
    return Job(actor.head, list(actor.head.parameters()), buffer, actor.loss, actor.head.config.to_dict(),
               actor.head.state_dict, actor.head.load_state_dict, base=config.base)


def a2c2_actor(data: dict, policy: ChunkGenerator, **keys) -> A2C2Actor:
    """The base with the head of a2c2 checkpoint ``data``."""
    from rapac_rl.baselines.a2c2 import A2C2Actor, A2C2Config, A2C2Head

    head = A2C2Head(A2C2Config(**data["spec"]))
    head.load_state_dict(data["state"])
    return A2C2Actor(policy, head, **keys)


def _load(ctx: MethodContext, path: Path | None) -> A2C2Actor:
    """The actor, with a warning where its head learned to correct chunks sampled at another noise scale."""
    actor = load_checkpoint(ctx, path)
    trained = actor.train_args.get("noise_scale", 1.0)
    if trained != ctx.noise_scale:
        print(f"warning: {actor.checkpoint} learned to correct base chunks sampled at noise scale {trained}, "
              f"now evaluated at {ctx.noise_scale}", file=sys.stderr)
    return actor


def _correction(actor: A2C2Actor):
    """The head's per-step correction, one transform per env (before the executor)."""
    return actor.correction


A2C2 = register(Method(
    name="a2c2", label="A2C2", description="frozen base + A2C2 per-step residual correction, request-aligned",
    alignment="request", tasks=LEARNED_TASKS, load=_load, corrector=_correction,
    training=Training(kind="a2c2", description="A2C2's residual correction head on a frozen base", job=a2c2_job,
                      actor=a2c2_actor, data=TRAINING_DATA | {"noise_scale": 1.0}, options=("noise_scale",))))
