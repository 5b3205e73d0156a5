"""Per-feature affine normalizers fitted on data and saved with the model's state."""

from __future__ import annotations

import torch
from torch import nn

MODES = ("minmax", "meanstd")


class Normalizer(nn.Module):
    """Maps features to a normalized space, ``(x - loc) / scale``, and back.

    ``"minmax"`` maps the data's range per feature to [-1, 1]; ``"meanstd"`` gives zero mean
    and unit variance. Features with (almost) no spread get ``scale = eps`` -> constant
    features normalize to 0. ``loc`` and ``scale`` are buffers, so they travel in the
    module's ``state_dict`` (and thus in checkpoints).

    Args:
        size: number of features (the last dim).
        mode: ``"minmax"`` or ``"meanstd"``.
        eps: smallest scale.

    Examples:
        >>> import torch
        >>> norm = Normalizer(2).fit(torch.tensor([[0.0, 1.0], [2.0, 1.0]]))
        >>> norm.normalize(torch.tensor([[1.0, 1.0], [2.0, 1.0]])).tolist()
        [[0.0, 0.0], [1.0, 0.0]]
        >>> norm.denormalize(torch.tensor([[-1.0, 0.0]])).tolist()
        [[0.0, 1.0]]
    """

    def __init__(self, size: int, mode: str = "minmax", eps: float = 1e-3):
        super().__init__()
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got mode={mode!r}")
        self.size, self.mode, self.eps = int(size), mode, float(eps)
        self.register_buffer("loc", torch.zeros(self.size))
        self.register_buffer("scale", torch.ones(self.size))

    @torch.no_grad()
    def fit(self, data: torch.Tensor) -> Normalizer:
        """Fits ``loc`` and ``scale`` on ``data`` of shape ``[..., size]``; returns self."""
        flat = data.reshape(-1, self.size).double()
        if self.mode == "minmax":
            low, high = flat.min(0).values, flat.max(0).values
            loc, scale = (high + low) / 2, (high - low) / 2
        else:
            loc, scale = flat.mean(0), flat.std(0, correction=0)
        self.loc.copy_(loc)
        self.scale.copy_(scale.clamp(min=self.eps))
        return self

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.loc) / self.scale

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.scale + self.loc

    def config(self) -> dict:
        """The constructor arguments (JSON-able)."""
        return {"size": self.size, "mode": self.mode, "eps": self.eps}

    def extra_repr(self) -> str:
        return f"size={self.size}, mode={self.mode!r}"
