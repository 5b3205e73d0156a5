"""RAPAC's pending-action encoder for a diffusion transformer: one memory token per pending slot."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class PendingTokenConfig:
    """Shape of a :class:`PendingTokenEncoder` (paper, Implementation Details: 256-d tokens at paper size)."""

    action_dim: int
    n_emb: int = 256
    max_delay: int = 7

    def to_dict(self) -> dict:
        return asdict(self)


class PendingTokenEncoder(nn.Module):
    """``g_phi`` for a DiT: normalized pending actions ``[*B, d_max, A]`` and mask ``[*B, d_max]`` -> tokens.

    Each slot's (action, validity bit) is encoded by a two-layer MLP with Mish into an
    ``n_emb``-d token, a learned position per slot is added, and the tokens of empty slots
    are zeroed. The result is ``(tokens [*B, d_max, n_emb], mask [*B, d_max])``: the
    :class:`~rapac_rl.policies.dit.DiffusionTransformer` appends the tokens to its condition
    memory and masks the empty ones out of the cross-attention.

    Examples:
        >>> import torch
        >>> enc = PendingTokenEncoder(PendingTokenConfig(action_dim=2, n_emb=16, max_delay=3))
        >>> tokens, mask = enc(torch.randn(4, 3, 2), torch.tensor([[True, False, False]] * 4))
        >>> tokens.shape, bool(tokens[:, 1:].abs().max() == 0)
        (torch.Size([4, 3, 16]), True)
    """

    def __init__(self, config: PendingTokenConfig):
        super().__init__()
        self.config = c = config
        self.fc1 = nn.Linear(c.action_dim + 1, c.n_emb)
        self.act = nn.Mish()
        self.fc2 = nn.Linear(c.n_emb, c.n_emb)
        self.position = nn.Parameter(torch.randn(c.max_delay, c.n_emb) * 0.02)

    def forward(self, pending: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        slots = torch.cat([pending, mask.unsqueeze(-1).to(pending.dtype)], -1)
        tokens = self.fc2(self.act(self.fc1(slots))) + self.position
        return tokens * mask.unsqueeze(-1).to(tokens.dtype), mask
