"""Flow-matching chunk policy: the base generator and its torchrl actor."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn

from rapac_rl.policies.flow_mixer import MIXER_LINEARS, FlowMixer, FlowMixerConfig
from rapac_rl.policies.generator_actor import GeneratorActor
from rapac_rl.policies.normalizer import Normalizer
from rapac_rl.policies.pending_encoder import PendingEncoder, PendingEncoderConfig

if TYPE_CHECKING:
    from rapac_rl.policies.rapac import RAPACConfig


class FlowPolicy(nn.Module):
    """A flow-matching generator of normalized action chunks ``[*B, H, A]``.

    Flow time runs from noise (``t = 0``) to data (``t = 1``): ``x_t = (1 - t) x_0 + t x_1``
    and the net regresses the velocity ``x_1 - x_0``. Sampling integrates ``steps`` Euler
    steps from the given noise. Observations and actions are normalized with the
    normalizers it carries (fit them on the demonstrations before training). It conditions
    on the current observation only (``obs_horizon = 1``); RAPAC's ``condition`` is the
    :class:`~rapac_rl.policies.PendingEncoder`'s feature ``[*B, H, channels]``, added to the
    mixer's input projection.

    Args:
        config: the velocity net's shape.
        steps: Euler steps at inference.
        obs_mode, action_mode: the normalizers' modes (``"meanstd"`` / ``"minmax"``).

    Examples:
        >>> import torch
        >>> policy = FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2, horizon=4))
        >>> _ = policy.fit_normalizers(torch.randn(100, 3), torch.rand(100, 2))
        >>> loss = policy.loss(torch.randn(16, 3), torch.randn(16, 4, 2))
        >>> policy.sample(torch.randn(5, 3), torch.randn(5, 4, 2)).shape
        torch.Size([5, 4, 2])
    """

    family = "flow"
    lora_targets = MIXER_LINEARS

    def __init__(
        self, config: FlowMixerConfig, steps: int = 5, obs_mode: str = "meanstd", action_mode: str = "minmax"
    ):
        super().__init__()
        self.config, self.steps = config, int(steps)
        self.net = FlowMixer(config)
        self.obs_norm = Normalizer(config.obs_dim, obs_mode)
        self.action_norm = Normalizer(config.action_dim, action_mode)

    def fit_normalizers(self, observations: torch.Tensor, actions: torch.Tensor) -> FlowPolicy:
        """Fits both normalizers on data ``[..., O]`` and ``[..., A]``; returns self."""
        self.obs_norm.fit(observations)
        self.action_norm.fit(actions)
        return self

    @property
    def obs_horizon(self) -> int:
        """Observation frames the policy conditions on: 1 (the current observation)."""
        return 1

    def loss(
        self,
        obs: torch.Tensor,
        target: torch.Tensor,
        condition: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Flow-matching loss on normalized observations ``[B, O]`` and target chunks ``[B, H, A]``."""
        noise = torch.randn(target.shape, generator=generator, device=target.device)
        t = torch.rand(target.shape[:-2], generator=generator, device=target.device)
        tt = t[..., None, None]
        x_t = (1 - tt) * noise + tt * target
        velocity = self.net(x_t, t, obs, condition)
        return nn.functional.mse_loss(velocity, target - noise)

    def times(self, batch_shape: torch.Size, device: torch.device) -> list[torch.Tensor]:
        """The Euler grid: flow times ``t_i = i / steps`` for ``i < steps``, each ``[*batch_shape]``."""
        return [torch.full(batch_shape, i / self.steps, device=device) for i in range(self.steps)]

    def sample(
        self,
        obs: torch.Tensor,
        noise: torch.Tensor,
        condition: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Integrates the flow from ``noise`` ``[*B, H, A]`` to a normalized chunk.

        The Euler integration is deterministic given the noise; ``generator`` is accepted
        for the interface that diffusion samplers share (they draw per-step noise from it).
        """
        x, dt = noise, 1.0 / self.steps
        for t in self.times(noise.shape[:-2], noise.device):
            x = x + dt * self.net(x, t, obs, condition)
        return x

    def pending_encoder(self, pathway: RAPACConfig) -> PendingEncoder:
        """RAPAC's encoder for this base: ``pathway.max_delay`` pending actions, each projected to a
        ``pathway.slot_dim`` feature, mapped to an ``H x channels`` input feature."""
        c = self.config
        return PendingEncoder(PendingEncoderConfig(action_dim=c.action_dim, horizon=c.horizon, channels=c.channels,
                                                   max_delay=pathway.max_delay, slot_dim=pathway.slot_dim))

    def spec(self) -> dict:
        """The constructor arguments (JSON-able), as checkpoints store them."""
        return {"net": self.config.to_dict(), "steps": self.steps,
                "obs_mode": self.obs_norm.mode, "action_mode": self.action_norm.mode}

    @classmethod
    def from_spec(cls, spec: dict) -> FlowPolicy:
        return cls(FlowMixerConfig(**spec["net"]), spec["steps"], spec["obs_mode"], spec["action_mode"])


class FlowActor(GeneratorActor):
    """A torchrl actor around a :class:`FlowPolicy`: reads ``"observation"``, writes ``"action_chunk"``.

    Chunks are in env units (de-normalized). Wrap it in
    :class:`~rapac_rl.policies.ChunkActor` to run it only at request steps. Executed with
    ``alignment="request"`` (the chunk starts at the request step). Arguments as
    :class:`~rapac_rl.policies.generator_actor.GeneratorActor`.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> policy = FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2))
        >>> actor = FlowActor(policy, noise_key="noise")
        >>> td = TensorDict(observation=torch.randn(4, 3), noise=torch.randn(4, 8, 2), batch_size=[4])
        >>> actor(td)["action_chunk"].shape
        torch.Size([4, 8, 2])
    """
