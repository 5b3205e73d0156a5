"""Diffusion chunk policy on a :class:`~rapac_rl.policies.dit.DiffusionTransformer`: DDPM training, DDPM/DDIM sampling.

The noise schedules are diffusers' ``DDPMScheduler`` / ``DDIMScheduler``; diffusers takes
seconds to import, so it is imported on the first loss or sample, not with this module.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from functools import cached_property
from typing import TYPE_CHECKING, Any

import torch
from torch import nn
from torch.nn import functional as F

from rapac_rl.extras import extra_required
from rapac_rl.policies.dit import DIT_LINEARS, DiffusionTransformer, DiTConfig
from rapac_rl.policies.generator_actor import GeneratorActor
from rapac_rl.policies.normalizer import Normalizer
from rapac_rl.policies.pending_tokens import PendingTokenConfig, PendingTokenEncoder

if TYPE_CHECKING:
    from rapac_rl.policies.rapac import RAPACConfig

SAMPLERS = ("ddpm", "ddim")

#: The sampler of each named size: DDIM with 10 steps on a CPU, DDPM with 100 as in the paper.
SIZE_SAMPLERS: dict[str, dict[str, Any]] = {
    "cpu": {"sampler": "ddim", "inference_steps": 10},
    "medium": {"sampler": "ddim", "inference_steps": 10},
    "paper": {"sampler": "ddpm", "inference_steps": 100},
}


@dataclass(frozen=True)
class NoiseSchedule:
    """The diffusion process: Diffusion Policy's (100 DDPM steps, squared-cosine betas, epsilon
    prediction, predicted clean samples clipped to [-1, 1]) and the sampler used at inference."""

    train_steps: int = 100
    sampler: str = "ddim"
    inference_steps: int = 10
    beta_schedule: str = "squaredcos_cap_v2"
    clip_sample: bool = True

    def __post_init__(self):
        if self.sampler not in SAMPLERS:
            raise ValueError(f"sampler must be one of {SAMPLERS}, got sampler={self.sampler!r}")

    def scheduler(self, sampler: str):
        """A fresh diffusers scheduler of kind ``sampler`` (``"ddpm"`` or ``"ddim"``) for this process."""
        with extra_required("robomimic"):
            from diffusers import DDIMScheduler, DDPMScheduler

        cls = DDPMScheduler if sampler == "ddpm" else DDIMScheduler
        return cls(num_train_timesteps=self.train_steps, beta_schedule=self.beta_schedule,
                   clip_sample=self.clip_sample, prediction_type="epsilon")

    def to_dict(self) -> dict:
        return asdict(self)


class DiffusionPolicy(nn.Module):
    """A DDPM generator of normalized action chunks ``[*B, H, A]`` conditioned on ``obs_horizon`` observations.

    Training noises a target chunk to a random step ``k`` of ``train_steps`` and regresses
    the noise (epsilon prediction). Sampling runs the schedule's sampler (DDPM or DDIM) for
    ``inference_steps`` from the given noise; DDPM's per-step noise comes from
    ``generator``. Observations ``[*B, To, O]`` (oldest first) and actions are normalized
    with the normalizers it carries, both ``"minmax"`` by default, as Diffusion Policy does
    (fit them on the demonstrations before training); ``obs_quaternions`` (start indices in the
    observation) are normalized as their sign-free rotation features
    (:func:`~rapac_rl.policies.normalizer.rotation_6d`), so ``config.obs_dim`` is the network's
    input width, two more per quaternion than the observation's. RAPAC's ``condition`` is the
    :class:`~rapac_rl.policies.PendingTokenEncoder`'s ``(tokens, mask)``, appended to the
    transformer's condition memory.

    Args:
        config: the transformer's shape.
        schedule: the diffusion process and its sampler.
        obs_mode, action_mode: the normalizers' modes.

    Examples:
        >>> import torch
        >>> policy = DiffusionPolicy(DiTConfig(obs_dim=3, action_dim=2, horizon=4, n_layer=1, n_emb=32))
        >>> _ = policy.fit_normalizers(torch.randn(100, 3), torch.rand(100, 2))
        >>> loss = policy.loss(torch.randn(16, 2, 3), torch.rand(16, 4, 2) * 2 - 1)
        >>> policy.sample(torch.randn(5, 2, 3), torch.randn(5, 4, 2)).shape
        torch.Size([5, 4, 2])
    """

    family = "dit"
    lora_targets = DIT_LINEARS

    def __init__(self, config: DiTConfig, schedule: NoiseSchedule | None = None, obs_mode: str = "minmax",
                 action_mode: str = "minmax", obs_quaternions: tuple[int, ...] = ()):
        super().__init__()
        self.schedule = schedule or NoiseSchedule()
        self.obs_norm = Normalizer(config.obs_dim, obs_mode, quaternions=obs_quaternions)
        self.config = config.replace(obs_dim=self.obs_norm.out_size)
        self.net = DiffusionTransformer(self.config)
        self.action_norm = Normalizer(config.action_dim, action_mode)

    @classmethod
    def named(cls, size: str, obs_quaternions: tuple[int, ...] = (), **fields) -> DiffusionPolicy:
        """The policy of a named size: :data:`~rapac_rl.policies.dit.DIT_SIZES` with its :data:`SIZE_SAMPLERS` sampler."""
        return cls(DiTConfig.named(size, **fields), NoiseSchedule(**SIZE_SAMPLERS[size]), obs_quaternions=obs_quaternions)

    @property
    def obs_horizon(self) -> int:
        """Observation frames the policy conditions on (the most recent ones)."""
        return self.config.obs_horizon

    @cached_property
    def train_scheduler(self):
        """The DDPM scheduler that noises training targets."""
        return self.schedule.scheduler("ddpm")

    @cached_property
    def inference_scheduler(self):
        """The sampler, with its ``inference_steps`` timesteps set."""
        scheduler = self.schedule.scheduler(self.schedule.sampler)
        scheduler.set_timesteps(self.schedule.inference_steps)
        return scheduler

    def use_sampler(self, sampler: str, inference_steps: int) -> DiffusionPolicy:
        """Samples with ``sampler`` (``"ddpm"`` or ``"ddim"``) in ``inference_steps`` steps from now on; returns self.

        The trained network is the same for both (a DDPM noise predictor): DDIM in fewer
        steps is the cheaper sampler, DDPM in all ``train_steps`` the paper's.
        """
        if not 1 <= inference_steps <= self.schedule.train_steps:
            raise ValueError(f"inference_steps must lie in 1..{self.schedule.train_steps}, got {inference_steps}")
        self.schedule = replace(self.schedule, sampler=sampler, inference_steps=inference_steps)
        self.__dict__.pop("inference_scheduler", None)
        return self

    def fit_normalizers(self, observations: torch.Tensor, actions: torch.Tensor) -> DiffusionPolicy:
        """Fits both normalizers on data ``[..., O]`` and ``[..., A]``; returns self."""
        self.obs_norm.fit(observations)
        self.action_norm.fit(actions)
        return self

    def loss(
        self,
        obs: torch.Tensor,
        target: torch.Tensor,
        condition: tuple[torch.Tensor, torch.Tensor] | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Noise-prediction loss on normalized observations ``[B, To, O]`` and target chunks ``[B, H, A]``."""
        noise = torch.randn(target.shape, generator=generator, device=target.device)
        k = torch.randint(self.schedule.train_steps, target.shape[:-2], generator=generator, device=target.device)
        noisy = self.train_scheduler.add_noise(target, noise, k)
        return F.mse_loss(self.net(noisy, k, obs, *_memory(condition)), noise)

    def sample(
        self,
        obs: torch.Tensor,
        noise: torch.Tensor,
        condition: tuple[torch.Tensor, torch.Tensor] | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Denoises ``noise`` ``[*B, H, A]`` into a normalized chunk with the schedule's sampler."""
        scheduler, memory = self.inference_scheduler, _memory(condition)
        x = noise
        for k in scheduler.timesteps:
            eps = self.net(x, k, obs, *memory)
            x = scheduler.step(eps, k, x, generator=generator).prev_sample
        return x

    def pending_encoder(self, pathway: RAPACConfig) -> PendingTokenEncoder:
        """RAPAC's encoder for this base: one ``n_emb``-d memory token per pending slot (``pathway.max_delay``)."""
        c = self.config
        return PendingTokenEncoder(PendingTokenConfig(action_dim=c.action_dim, n_emb=c.n_emb,
                                                      max_delay=pathway.max_delay))

    def spec(self) -> dict:
        """The constructor arguments (JSON-able), as checkpoints store them."""
        quaternions = self.obs_norm.quaternions
        net = self.config.replace(obs_dim=self.obs_norm.size).to_dict()
        return {"family": self.family, "net": net, "schedule": self.schedule.to_dict(),
                "obs_mode": self.obs_norm.mode, "action_mode": self.action_norm.mode,
                **({"obs_quaternions": list(quaternions)} if quaternions else {})}

    @classmethod
    def from_spec(cls, spec: dict) -> DiffusionPolicy:
        return cls(DiTConfig(**spec["net"]), NoiseSchedule(**spec["schedule"]), spec["obs_mode"], spec["action_mode"],
                   tuple(spec.get("obs_quaternions", ())))


def _memory(condition: tuple[torch.Tensor, torch.Tensor] | None) -> tuple:
    """The transformer's ``(memory, memory_mask)`` arguments from RAPAC's condition (none without it)."""
    return () if condition is None else tuple(condition)


class DiffusionActor(GeneratorActor):
    """A torchrl actor around a :class:`DiffusionPolicy`: reads ``"observation_history"``, writes ``"action_chunk"``.

    The history ``[*B, obs_horizon, O]`` comes from
    :func:`~rapac_rl.transforms.ObservationHistory` on the env. Chunks are in env units.
    Executed with ``alignment="request"``. Arguments as
    :class:`~rapac_rl.policies.generator_actor.GeneratorActor`.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> policy = DiffusionPolicy(DiTConfig(obs_dim=3, action_dim=2, n_layer=1, n_emb=32))
        >>> actor = DiffusionActor(policy, generator=torch.Generator().manual_seed(0))
        >>> td = TensorDict(observation_history=torch.randn(4, 2, 3), batch_size=[4])
        >>> actor(td)["action_chunk"].shape
        torch.Size([4, 16, 2])
    """
