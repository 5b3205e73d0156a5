"""A time-conditioned MLP-Mixer over the H action tokens of a chunk, with adaLN-zero."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import torch
from torch import nn

#: Named sizes: "cpu" trains in minutes on a laptop core; "paper" is RTC's Kinetix
#: reference (4 blocks, 256 channels, about 3M parameters); "medium" is the paper's depth at
#: half its width (about 0.76M parameters), a quarter of its cost and checkpoint size.
MIXER_SIZES: dict[str, dict[str, int]] = {
    "cpu": {"channels": 64, "blocks": 2, "token_hidden": 16, "channel_hidden": 128},
    "medium": {"channels": 128, "blocks": 4, "token_hidden": 32, "channel_hidden": 256},
    "paper": {"channels": 256, "blocks": 4, "token_hidden": 64, "channel_hidden": 512},
}

#: Every linear projection of :class:`FlowMixer` (the LoRA targets of RAPAC on a flow base).
MIXER_LINEARS = (
    "action_proj", "obs_proj", "time_fc1", "time_fc2", "token_fc1", "token_fc2",
    "channel_fc1", "channel_fc2", "modulation", "final_modulation", "out_proj",
)


@dataclass(frozen=True)
class FlowMixerConfig:
    """Shape of a :class:`FlowMixer`.

    Examples:
        >>> FlowMixerConfig.named("paper", obs_dim=108, action_dim=6).channels
        256
    """

    obs_dim: int
    action_dim: int
    horizon: int = 8
    channels: int = 64
    blocks: int = 2
    token_hidden: int = 16
    channel_hidden: int = 128

    @classmethod
    def named(cls, size: str, **fields) -> FlowMixerConfig:
        """The config of a named size (``"cpu"`` or ``"paper"``), with ``fields`` set."""
        if size not in MIXER_SIZES:
            raise ValueError(f"unknown model size {size!r}; known: {sorted(MIXER_SIZES)}")
        return cls(**{**MIXER_SIZES[size], **fields})

    def to_dict(self) -> dict:
        return asdict(self)

    def replace(self, **fields) -> FlowMixerConfig:
        return replace(self, **fields)


def time_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal features ``[*B, dim]`` of flow times ``t`` in [0, 1] (shape ``[*B]``)."""
    half = dim // 2
    freqs = torch.exp(-math.log(10_000.0) * torch.arange(half, device=t.device) / half)
    angles = 1000.0 * t.unsqueeze(-1) * freqs
    return torch.cat([angles.sin(), angles.cos()], -1)


def _modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    return x * (1 + scale.unsqueeze(-2)) + shift.unsqueeze(-2)


class MixerBlock(nn.Module):
    """Token mixing over the H tokens, then channel mixing, each gated by adaLN-zero."""

    def __init__(self, tokens: int, channels: int, token_hidden: int, channel_hidden: int):
        super().__init__()
        self.norm1 = nn.LayerNorm(channels, elementwise_affine=False, eps=1e-6)
        self.token_fc1 = nn.Linear(tokens, token_hidden)
        self.token_fc2 = nn.Linear(token_hidden, tokens)
        self.norm2 = nn.LayerNorm(channels, elementwise_affine=False, eps=1e-6)
        self.channel_fc1 = nn.Linear(channels, channel_hidden)
        self.channel_fc2 = nn.Linear(channel_hidden, channels)
        self.act = nn.GELU(approximate="tanh")
        self.modulation = nn.Linear(channels, 6 * channels)
        nn.init.zeros_(self.modulation.weight)
        nn.init.zeros_(self.modulation.bias)

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        shift1, scale1, gate1, shift2, scale2, gate2 = self.modulation(cond).chunk(6, -1)
        h = _modulate(self.norm1(x), shift1, scale1).transpose(-1, -2)
        h = self.token_fc2(self.act(self.token_fc1(h))).transpose(-1, -2)
        x = x + gate1.unsqueeze(-2) * h
        h = _modulate(self.norm2(x), shift2, scale2)
        h = self.channel_fc2(self.act(self.channel_fc1(h)))
        return x + gate2.unsqueeze(-2) * h


class FlowMixer(nn.Module):
    """The velocity field ``v(x_t, t | o)`` of a flow policy over ``H x A`` action chunks.

    Input projection (per token): ``action_proj(x_t) + obs_proj(o) + position``, plus an
    optional ``feature`` ``[*B, H, channels]`` added residually (RAPAC's pending-action
    pathway). The flow time conditions every block through adaLN-zero modulation, so a
    fresh model outputs zero velocity.

    Examples:
        >>> import torch
        >>> net = FlowMixer(FlowMixerConfig(obs_dim=5, action_dim=2))
        >>> v = net(torch.randn(3, 8, 2), torch.rand(3), torch.randn(3, 5))
        >>> v.shape, bool(v.abs().max() == 0)
        (torch.Size([3, 8, 2]), True)
    """

    def __init__(self, config: FlowMixerConfig):
        super().__init__()
        self.config = c = config
        self.action_proj = nn.Linear(c.action_dim, c.channels)
        self.obs_proj = nn.Linear(c.obs_dim, c.channels)
        self.position = nn.Parameter(torch.randn(c.horizon, c.channels) * 0.02)
        self.time_fc1 = nn.Linear(c.channels, c.channels)
        self.time_fc2 = nn.Linear(c.channels, c.channels)
        self.blocks = nn.ModuleList(
            MixerBlock(c.horizon, c.channels, c.token_hidden, c.channel_hidden) for _ in range(c.blocks)
        )
        self.final_norm = nn.LayerNorm(c.channels, elementwise_affine=False, eps=1e-6)
        self.final_modulation = nn.Linear(c.channels, 2 * c.channels)
        self.out_proj = nn.Linear(c.channels, c.action_dim)
        for layer in (self.final_modulation, self.out_proj):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def embed(self, x: torch.Tensor, obs: torch.Tensor, feature: torch.Tensor | None = None) -> torch.Tensor:
        """The input projection: tokens ``[*B, H, channels]``."""
        tokens = self.action_proj(x) + self.obs_proj(obs).unsqueeze(-2) + self.position
        return tokens if feature is None else tokens + feature

    def forward(
        self, x: torch.Tensor, t: torch.Tensor, obs: torch.Tensor, feature: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Velocity ``[*B, H, A]`` at ``x`` ``[*B, H, A]``, times ``t`` ``[*B]``, observations ``[*B, O]``."""
        cond = time_embedding(t, self.config.channels)
        cond = nn.functional.silu(self.time_fc2(nn.functional.silu(self.time_fc1(cond))))
        h = self.embed(x, obs, feature)
        for block in self.blocks:
            h = block(h, cond)
        shift, scale = self.final_modulation(cond).chunk(2, -1)
        return self.out_proj(_modulate(self.final_norm(h), shift, scale))
