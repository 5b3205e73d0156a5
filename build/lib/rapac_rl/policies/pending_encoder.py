"""RAPAC's pending-action encoder: the pending actions as a residual on the input projection."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class PendingEncoderConfig:
    """Shape of a :class:`PendingEncoder` (paper, Implementation Details: 64-d slots, H x 256 out)."""

    action_dim: int
    horizon: int = 8
    channels: int = 128
    max_delay: int = 4
    slot_dim: int = 64

    def to_dict(self) -> dict:
        return asdict(self)


class PendingEncoder(nn.Module):
    """``g_phi``: normalized pending actions ``[*B, d_max, A]`` and mask ``[*B, d_max]`` -> ``[*B, H, C]``.

    Each slot's (action, validity bit) is projected to a ``slot_dim`` feature; the ordered
    slot features are flattened and mapped to an ``H x C`` feature that the flow net adds
    to its input projection. The output layer starts at zero, so training starts at the
    base policy.

    Examples:
        >>> import torch
        >>> enc = PendingEncoder(PendingEncoderConfig(action_dim=2))
        >>> feature = enc(torch.randn(3, 4, 2), torch.tensor([[True, False, False, False]] * 3))
        >>> feature.shape, bool(feature.abs().max() == 0)
        (torch.Size([3, 8, 128]), True)
    """

    def __init__(self, config: PendingEncoderConfig):
        super().__init__()
        self.config = c = config
        self.slot_proj = nn.Linear(c.action_dim + 1, c.slot_dim)
        self.act = nn.Mish()
        self.out = nn.Linear(c.max_delay * c.slot_dim, c.horizon * c.channels)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, pending: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        c = self.config
        slots = self.act(self.slot_proj(torch.cat([pending, mask.unsqueeze(-1).to(pending.dtype)], -1)))
        return self.out(slots.flatten(-2)).unflatten(-1, (c.horizon, c.channels))
