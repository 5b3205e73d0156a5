"""The torchrl actor around a chunk generator of either base family (flow or diffusion).

A generator is the base policy: :class:`~rapac_rl.policies.FlowPolicy` or
:class:`~rapac_rl.policies.DiffusionPolicy`. Both expose the interface of
:class:`ChunkGenerator`, so that one actor, one RAPAC pathway and one set of baselines serve
both: the pathway asks the base for its pending-action encoder and hands the encoder's
output back to ``sample`` / ``loss`` as ``condition``.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn

from rapac_rl.policies.normalizer import Normalizer

#: Where a generator with an observation history (``obs_horizon > 1``) reads it:
#: ``[*B, obs_horizon, O]``, oldest frame first (see :func:`rapac_rl.transforms.ObservationHistory`).
HISTORY_KEY = "observation_history"


class ChunkGenerator(Protocol):
    """What the actors, the RAPAC pathway and the baselines need of a base policy.

    ``config`` has ``obs_dim``, ``action_dim`` and ``horizon``; ``net`` is the module LoRA
    adapts (``lora_targets`` name its linears); observations are ``[*B, O]`` when
    ``obs_horizon == 1`` and ``[*B, obs_horizon, O]`` otherwise, normalized with ``obs_norm``.
    """

    family: str
    config: Any
    net: nn.Module
    obs_norm: Normalizer
    action_norm: Normalizer
    lora_targets: tuple[str, ...]

    @property
    def obs_horizon(self) -> int: ...

    def sample(self, obs: torch.Tensor, noise: torch.Tensor, condition: Any = None,
               generator: torch.Generator | None = None) -> torch.Tensor: ...

    def loss(self, obs: torch.Tensor, target: torch.Tensor, condition: Any = None,
             generator: torch.Generator | None = None) -> torch.Tensor: ...

    def pending_encoder(self, pathway: Any) -> nn.Module: ...

    def spec(self) -> dict: ...


def check_noise_scale(noise_scale: float) -> float:
    """``noise_scale`` if it is a finite number >= 0; a ValueError naming it otherwise."""
    if not (math.isfinite(noise_scale) and noise_scale >= 0):
        raise ValueError(f"noise_scale must be a finite number >= 0, got {noise_scale}")
    return float(noise_scale)


def default_observation_key(policy: ChunkGenerator) -> str:
    """``"observation"`` for a single-frame generator, :data:`HISTORY_KEY` for one with a history."""
    return "observation" if policy.obs_horizon == 1 else HISTORY_KEY


class GeneratorActor(TensorDictModuleBase):
    """Reads the (normalized) observation, samples a chunk, writes it de-normalized to ``"action_chunk"``.

    Executed with ``alignment="request"`` (the chunk starts at the request step). Wrap it
    in :class:`~rapac_rl.policies.ChunkActor` to run it only at request steps. Subclasses
    change :meth:`generate` (RAPAC's conditioning, RTC's guidance).

    Args:
        policy: the base generator.

    Keyword Args:
        observation_key: where the observation is read (default: :func:`default_observation_key`).
        chunk_key: where the chunk is written.
        noise_key: if set, the initial noise ``[*B, H, A]`` is read from this key (for exact
            comparisons, used as given); otherwise it is drawn with ``generator``.
        noise_scale: the drawn initial noise is ``noise_scale * N(0, I)``: 1 samples the
            learned chunk distribution, smaller values sample closer to its mode and 0 makes a
            flow or DDIM sampler deterministic (a DDPM sampler's per-step noise is not scaled).
        generator: the noise generator (the global one if None); a DDPM sampler also draws
            its per-step noise from it.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from rapac_rl.policies import FlowMixerConfig, FlowPolicy
        >>> actor = GeneratorActor(FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2)))
        >>> actor.in_keys, actor(TensorDict(observation=torch.randn(4, 3), batch_size=[4]))["action_chunk"].shape
        (['observation'], torch.Size([4, 8, 2]))
    """

    alignment = "request"

    def __init__(
        self,
        policy: ChunkGenerator,
        *,
        observation_key: NestedKey | None = None,
        chunk_key: NestedKey = "action_chunk",
        noise_key: NestedKey | None = None,
        generator: torch.Generator | None = None,
        noise_scale: float = 1.0,
    ):
        super().__init__()
        self.policy = policy
        self.observation_key = default_observation_key(policy) if observation_key is None else observation_key
        self.noise_key, self.generator = noise_key, generator
        self.noise_scale = check_noise_scale(noise_scale)
        self.in_keys = [self.observation_key] + ([noise_key] if noise_key is not None else [])
        self.out_keys = [chunk_key]

    def noise(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The initial noise of the sampler for the rows of ``tensordict``."""
        if self.noise_key is not None:
            return tensordict.get(self.noise_key)
        c = self.policy.config
        shape = (*tensordict.shape, c.horizon, c.action_dim)
        return self.noise_scale * torch.randn(shape, generator=self.generator, device=tensordict.device)

    def generate(self, obs: torch.Tensor, noise: torch.Tensor, tensordict: TensorDictBase) -> torch.Tensor:
        """A normalized chunk from normalized observations and noise (subclasses add conditioning)."""
        return self.policy.sample(obs, noise, generator=self.generator)

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = self.policy.obs_norm.normalize(tensordict.get(self.observation_key))
        chunk = self.generate(obs, self.noise(tensordict), tensordict)
        return tensordict.set(self.out_keys[0], self.policy.action_norm.denormalize(chunk))
