"""A diffusion transformer over the H noisy action tokens of a chunk, in the style of Diffusion Policy's.

The noise predictor ``eps(x_k, k | o_{t-1}, o_t)``: the diffusion step and each of the
``obs_horizon`` observations are condition tokens, encoded by an MLP into the condition
memory; the H action tokens pass through pre-norm decoder blocks with causal
self-attention and cross-attention to that memory. Extra memory tokens (RAPAC's pending
actions) can be appended to the memory with their own attention mask.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import torch
from torch import nn
from torch.nn import functional as F

#: Named sizes: "cpu" trains on a laptop core; "paper" is Diffusion Policy's transformer
#: (8 layers, 4 heads, 256-d embeddings), the size of the paper's RoboMimic base; "medium"
#: (6 layers, 192-d, about 3.9M parameters on Square) costs 2.7 times "cpu" per training step
#: on a CPU core, "paper" 5.4 times (docs/benchmarks.md, "The diffusion transformer's sizes").
DIT_SIZES: dict[str, dict[str, int]] = {
    "cpu": {"n_layer": 4, "n_head": 4, "n_emb": 128},
    "medium": {"n_layer": 6, "n_head": 4, "n_emb": 192},
    "paper": {"n_layer": 8, "n_head": 4, "n_emb": 256},
}

#: Every linear projection of :class:`DiffusionTransformer` (the LoRA targets of RAPAC on a DiT base).
DIT_LINEARS = (
    "input_emb", "cond_obs_emb", "cond_fc1", "cond_fc2", "qkv", "attn_out",
    "cross_q", "cross_kv", "cross_out", "ff1", "ff2", "head",
)


@dataclass(frozen=True)
class DiTConfig:
    """Shape of a :class:`DiffusionTransformer` (dropouts as Diffusion Policy's low-dim config).

    Examples:
        >>> DiTConfig.named("paper", obs_dim=23, action_dim=7).n_emb
        256
    """

    obs_dim: int
    action_dim: int
    horizon: int = 16
    obs_horizon: int = 2
    n_layer: int = 4
    n_head: int = 4
    n_emb: int = 128
    p_drop_emb: float = 0.0
    p_drop_attn: float = 0.01

    @classmethod
    def named(cls, size: str, **fields) -> DiTConfig:
        """The config of a named size (a key of :data:`DIT_SIZES`), with ``fields`` set."""
        if size not in DIT_SIZES:
            raise ValueError(f"unknown model size {size!r}; known: {sorted(DIT_SIZES)}")
        return cls(**{**DIT_SIZES[size], **fields})

    def to_dict(self) -> dict:
        return asdict(self)

    def replace(self, **fields) -> DiTConfig:
        return replace(self, **fields)


def step_embedding(k: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal features ``[B, dim]`` of integer diffusion steps ``k`` ``[B]``."""
    half = dim // 2
    freqs = torch.exp(-math.log(10_000.0) / (half - 1) * torch.arange(half, device=k.device))
    angles = k.to(torch.float32).unsqueeze(-1) * freqs
    return torch.cat([angles.sin(), angles.cos()], -1)


def _attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, heads: int, mask: torch.Tensor | None,
               dropout: float) -> torch.Tensor:
    """Multi-head scaled dot-product attention on ``[B, L, E]`` tensors; ``mask`` True = attend (None: all)."""
    def split(x: torch.Tensor) -> torch.Tensor:  # [B, L, E] -> [B, heads, L, E / heads]
        return x.unflatten(-1, (heads, -1)).transpose(1, 2)

    out = F.scaled_dot_product_attention(split(q), split(k), split(v), attn_mask=mask, dropout_p=dropout)
    return out.transpose(1, 2).flatten(-2)


class DecoderBlock(nn.Module):
    """Pre-norm decoder layer: causal self-attention, cross-attention to the memory, GELU MLP."""

    def __init__(self, n_emb: int, n_head: int, dropout: float):
        super().__init__()
        self.n_head, self.dropout = n_head, dropout
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(n_emb), nn.LayerNorm(n_emb), nn.LayerNorm(n_emb)
        self.qkv = nn.Linear(n_emb, 3 * n_emb)
        self.attn_out = nn.Linear(n_emb, n_emb)
        self.cross_q = nn.Linear(n_emb, n_emb)
        self.cross_kv = nn.Linear(n_emb, 2 * n_emb)
        self.cross_out = nn.Linear(n_emb, n_emb)
        self.ff1 = nn.Linear(n_emb, 4 * n_emb)
        self.ff2 = nn.Linear(4 * n_emb, n_emb)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, memory: torch.Tensor, self_mask: torch.Tensor,
                memory_mask: torch.Tensor | None) -> torch.Tensor:
        p = self.dropout if self.training else 0.0
        q, k, v = self.qkv(self.norm1(x)).chunk(3, -1)
        x = x + self.drop(self.attn_out(_attention(q, k, v, self.n_head, self_mask, p)))
        k, v = self.cross_kv(memory).chunk(2, -1)
        x = x + self.drop(self.cross_out(_attention(self.cross_q(self.norm2(x)), k, v, self.n_head, memory_mask, p)))
        return x + self.drop(self.ff2(self.drop(F.gelu(self.ff1(self.norm3(x))))))


class DiffusionTransformer(nn.Module):
    """The noise predictor of a diffusion chunk policy: ``eps [*B, H, A]`` at noisy chunks ``x``.

    Condition memory: the diffusion-step token and ``obs_horizon`` observation tokens, plus
    learned positions, through a two-layer Mish MLP. Action token ``i`` sees action tokens
    ``<= i`` (causal self-attention) and the whole condition memory. Diffusion Policy lets
    an action token see the observations up to its own time step; its chunks start at the
    oldest observation, which masks the newest one from the first action. Here a chunk
    starts at the current step (the executor's timeline), after every observation, so the
    same rule hides nothing. ``memory`` ``[*B, M, n_emb]`` with ``memory_mask`` ``[*B, M]``
    (True = attend) is appended after the condition memory; every action token sees it
    where its mask is True.

    Examples:
        >>> import torch
        >>> net = DiffusionTransformer(DiTConfig(obs_dim=5, action_dim=2, n_layer=1, n_emb=32))
        >>> eps = net(torch.randn(3, 16, 2), torch.tensor([0, 50, 99]), torch.randn(3, 2, 5))
        >>> eps.shape
        torch.Size([3, 16, 2])
    """

    def __init__(self, config: DiTConfig):
        super().__init__()
        self.config = c = config
        conditions = 1 + c.obs_horizon
        self.input_emb = nn.Linear(c.action_dim, c.n_emb)
        self.pos_emb = nn.Parameter(torch.zeros(c.horizon, c.n_emb))
        self.cond_obs_emb = nn.Linear(c.obs_dim, c.n_emb)
        self.cond_pos_emb = nn.Parameter(torch.zeros(conditions, c.n_emb))
        self.drop = nn.Dropout(c.p_drop_emb)
        self.cond_fc1 = nn.Linear(c.n_emb, 4 * c.n_emb)
        self.cond_fc2 = nn.Linear(4 * c.n_emb, c.n_emb)
        self.blocks = nn.ModuleList(DecoderBlock(c.n_emb, c.n_head, c.p_drop_attn) for _ in range(c.n_layer))
        self.ln_f = nn.LayerNorm(c.n_emb)
        self.head = nn.Linear(c.n_emb, c.action_dim)
        tokens = torch.arange(c.horizon)
        self.register_buffer("self_mask", tokens.unsqueeze(-1) >= tokens, persistent=False)
        self.apply(self._init)
        nn.init.normal_(self.pos_emb, std=0.02)
        nn.init.normal_(self.cond_pos_emb, std=0.02)

    @staticmethod
    def _init(module: nn.Module) -> None:
        if isinstance(module, nn.Linear):
            nn.init.normal_(module.weight, std=0.02)
            nn.init.zeros_(module.bias)

    def condition_memory(self, k: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """The encoded condition tokens ``[B, 1 + obs_horizon, n_emb]`` for steps ``[B]`` and observations ``[B, To, O]``."""
        tokens = torch.cat([step_embedding(k, self.config.n_emb).unsqueeze(-2), self.cond_obs_emb(obs)], -2)
        tokens = self.drop(tokens + self.cond_pos_emb)
        return self.cond_fc2(F.mish(self.cond_fc1(tokens)))

    def forward(
        self,
        x: torch.Tensor,
        k: torch.Tensor,
        obs: torch.Tensor,
        memory: torch.Tensor | None = None,
        memory_mask: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """``eps`` at ``x`` ``[*B, H, A]``, steps ``k`` ``[*B]`` (or a scalar), observations ``[*B, To, O]``."""
        c, lead = self.config, x.shape[:-2]
        x, obs = x.reshape(-1, c.horizon, c.action_dim), obs.reshape(-1, c.obs_horizon, c.obs_dim)
        cond, mask = self.condition_memory(k.expand(lead).reshape(-1), obs), None
        if memory is not None:
            batch = cond.shape[0]
            mask = torch.cat([torch.ones(batch, cond.shape[1], dtype=torch.bool, device=cond.device),
                              memory_mask.reshape(batch, -1)], -1)[:, None, None, :]
            cond = torch.cat([cond, memory.reshape(batch, -1, c.n_emb)], -2)
        h = self.drop(self.input_emb(x) + self.pos_emb)
        for block in self.blocks:
            h = block(h, cond, self.self_mask, mask)
        return self.head(self.ln_f(h)).reshape(*lead, c.horizon, c.action_dim)
