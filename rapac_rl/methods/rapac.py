"""RAPAC-DP: a pending-action encoder and LoRA on the frozen base, response-aligned, and the
Table I variants that add its parts one at a time.

- ``rapac-lora``: LoRA on request-aligned targets, no pending input;
- ``rapac-target``: LoRA on response-aligned targets, no pending input;
- ``rapac-delay``: ``rapac-target`` told d: the encoder reads the pending slots' validity mask
  only, not the actions (the paper's "+ target" row, 87% delay-free, must know d; Table I does
  not say how);
- ``rapac``: the whole pathway (the pending actions through the encoder);
- ``rapac-bypass``: ``rapac``'s checkpoint, with the frozen base wherever nothing is pending
  (every request at ``d = 0``): :attr:`~rapac_rl.policies.RAPACActor.bypass_when_empty`;
- ``rapac-bypass-d0``: ``rapac``'s checkpoint, with the frozen base where the link's delay is 0 and
  the pathway everywhere at ``d >= 1``, each episode's first request (served at delay 0) included:
  the paper's deployment option of bypassing the pathway "when delay is absent", with d known.

Each trains its own checkpoint (``python -m rapac_rl.train rapac-lora --base BASE``); all are
``"rapac"`` checkpoints whose spec names the variant (:class:`~rapac_rl.policies.RAPACConfig`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from rapac_rl.methods.naive import LEARNED_TASKS
from rapac_rl.methods.registry import Job, Method, MethodContext, Training, frozen_base, load_checkpoint, register

if TYPE_CHECKING:
    from rapac_rl.cli.train import TrainConfig
    from rapac_rl.policies.generator_actor import ChunkGenerator
    from rapac_rl.policies.rapac import RAPACActor


def rapac_job(config: TrainConfig, demos, generator) -> Job:
    """The pathway of ``config.variant`` for delays ``config.min_delay..config.max_delay`` on the frozen
    ``config.base``."""
    from rapac_rl.data.samples import sample_buffer
    from rapac_rl.policies import RAPACActor, RAPACConfig

    policy = frozen_base(config)
    actor = RAPACActor(policy, RAPACConfig(variant=config.variant, max_delay=config.max_delay))
    report = actor.parameter_report()
    print(f"rapac '{config.variant}': trainable {report['trainable']:,} parameters "
          f"(LoRA {report['lora']:,} + encoder {report['encoder']:,}) = {report['trainable_share']:.2%} "
          f"of the frozen base's {report['base']:,} (LoRA alone {report['lora_share']:.2%})")
    buffer = sample_buffer(demos, policy.config.horizon, actor.config.train_max_delay, config.batch_size,
                           policy.obs_norm, policy.action_norm, generator, obs_horizon=policy.obs_horizon,
                           min_delay=config.min_delay)
    return Job(actor, actor.trainable_parameters(), buffer, lambda batch: actor.loss(batch, generator),
               actor.config.to_dict(), actor.pathway_state_dict, actor.load_pathway_state_dict, base=config.base)


def rapac_actor(data: dict, policy: ChunkGenerator, **keys) -> RAPACActor:
    """The pathway of rapac checkpoint ``data`` (its variant) on the base."""
    from rapac_rl.policies.rapac import RAPACActor, RAPACConfig

    actor = RAPACActor(policy, RAPACConfig.from_dict(data["spec"]), **keys)
    actor.load_pathway_state_dict(data["state"])
    return actor


def _rapac(name: str, variant: str, label: str, description: str, alignment: str, default: bool = False) -> Method:
    training = Training(kind="rapac", description=f"RAPAC's pathway, variant {variant!r}, on a frozen base",
                        job=rapac_job, actor=rapac_actor, options=("max_delay", "min_delay"),
                        fixed={"variant": variant})
    return register(Method(name=name, label=label, description=description, alignment=alignment,
                           tasks=LEARNED_TASKS, load=load_checkpoint, training=training, default=default))


RAPAC = _rapac("rapac", "full", "RAPAC-DP", "RAPAC-DP: pending encoder + LoRA, response-aligned", "response", default=True)
RAPAC_LORA = _rapac("rapac-lora", "lora", "+ LoRA", "ablation: LoRA on request-aligned targets, no pending input", "request")
RAPAC_TARGET = _rapac("rapac-target", "target", "+ response-aligned target",
                      "ablation: LoRA on response-aligned targets, no pending input", "response")
RAPAC_DELAY = _rapac("rapac-delay", "delay", "+ response-aligned target, told d",
                     "ablation: LoRA on response-aligned targets, the encoder told d but not the actions", "response")


def bypassing_actor(ctx: MethodContext, path: Path | None) -> RAPACActor:
    """The ``rapac`` checkpoint's actor, bypassing its pathway on requests with nothing pending."""
    actor = load_checkpoint(ctx, path)
    if actor.encoder is None:
        raise ValueError(f"{path} is RAPAC variant {actor.config.variant!r}, which reads no pending actions; "
                         "rapac-bypass needs the full variant")
    actor.bypass_when_empty = True
    return actor


RAPAC_BYPASS = register(Method(
    name="rapac-bypass", label="RAPAC-DP, base when nothing pending",
    description="RAPAC-DP's checkpoint; the frozen base exactly where no action is pending (d = 0)",
    alignment="response", tasks=LEARNED_TASKS, load=bypassing_actor, reuses="rapac", default=False))


def delay_free_bypassing_actor(ctx: MethodContext, path: Path | None) -> RAPACActor:
    """The ``rapac`` checkpoint's actor, the frozen base throughout where the link's delay is 0."""
    if ctx.delay is None:
        raise ValueError(f"rapac-bypass-d0 on {ctx.task}: the rollout's delay is not a fixed integer, so whether "
                         "the link is delay-free is not known; give a fixed delay (e.g. --delays 0-4)")
    return bypassing_actor(ctx, path) if ctx.delay == 0 else load_checkpoint(ctx, path)


RAPAC_BYPASS_D0 = register(Method(
    name="rapac-bypass-d0", label="RAPAC-DP, base when d = 0",
    description="RAPAC-DP's checkpoint; the frozen base exactly where the link's delay is 0, the pathway at d >= 1",
    alignment="response", tasks=LEARNED_TASKS, load=delay_free_bypassing_actor, reuses="rapac", default=False))
