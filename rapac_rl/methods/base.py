"""The delay-free base policy: trained by behaviour cloning, reused frozen by every method.

``python -m rapac_rl.train base`` fits a flow MLP-Mixer (Kinetix) or a diffusion
transformer (RoboMimic) to the demonstrations; a base checkpoint loads as that family's
actor (Naive's).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rapac_rl.methods.registry import Job, Training, register_training

if TYPE_CHECKING:
    from rapac_rl.cli.train import TrainConfig
    from rapac_rl.policies.generator_actor import ChunkGenerator, GeneratorActor


def base_job(config: TrainConfig, demos, generator) -> Job:
    """Behaviour cloning of a fresh base of ``config.policy`` and ``config.size`` on ``demos``."""
    from rapac_rl.data.samples import sample_buffer
    from rapac_rl.policies import DiffusionPolicy, FlowMixerConfig, FlowPolicy

    dims = {"obs_dim": demos["observation"].shape[-1], "action_dim": demos["action"].shape[-1],
            "horizon": config.horizon}
    if config.quaternion_features and config.policy != "dit":
        raise ValueError(f"--quaternion-features applies to diffusion-transformer bases, not --policy {config.policy}")
    if config.policy == "dit":
        quaternions = observation_quaternions(config.task) if config.quaternion_features else ()
        policy = DiffusionPolicy.named(config.size, obs_quaternions=quaternions, **dims)
        s = policy.schedule
        name = f"diffusion transformer '{config.size}' ({s.sampler.upper()}, {s.inference_steps} steps)"
        if quaternions:
            name += f", quaternions at {list(quaternions)} sign-free"
    else:
        policy, name = FlowPolicy(FlowMixerConfig.named(config.size, **dims)), f"flow mixer '{config.size}'"
    policy.fit_normalizers(demos["observation"], demos["action"])
    buffer = sample_buffer(demos, policy.config.horizon, 0, config.batch_size, policy.obs_norm, policy.action_norm,
                           generator, obs_horizon=policy.obs_horizon)
    print(f"base: {name}, {sum(p.numel() for p in policy.parameters()):,} parameters")
    return Job(policy, list(policy.parameters()), buffer,
               lambda batch: policy.loss(batch["observation"], batch["target", "actions"], generator=generator),
               policy.spec(), policy.state_dict, policy.load_state_dict)


def observation_quaternions(task: str) -> tuple[int, ...]:
    """Where ``task``'s observation holds quaternions (its RoboMimic low-dim layout)."""
    from rapac_rl.data.robomimic_low_dim import LOW_DIM
    from rapac_rl.envs.robomimic.tasks import TASK_SPECS

    family, _, name = task.partition("/")
    if family != "robomimic" or name not in TASK_SPECS:
        raise ValueError(f"--quaternion-features needs a RoboMimic task's observation layout; {task!r} has none")
    return LOW_DIM[TASK_SPECS[name].delta_task].quaternions


def base_actor(data: dict, policy: ChunkGenerator, **keys) -> GeneratorActor:
    """The actor of a base checkpoint's family: a :class:`~rapac_rl.policies.FlowActor` or a
    :class:`~rapac_rl.policies.DiffusionActor`."""
    from rapac_rl.policies import DiffusionActor, FlowActor
    from rapac_rl.policies.checkpoint import family

    return {"flow": FlowActor, "dit": DiffusionActor}[family(data["spec"])](policy, **keys)


BASE = register_training("base", Training(
    kind="base", description="the delay-free base policy, by behaviour cloning", job=base_job, actor=base_actor,
    needs_base=False, options=("quaternion_features", "init")))
