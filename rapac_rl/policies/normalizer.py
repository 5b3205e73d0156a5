"""Per-feature affine normalizers fitted on data and saved with the model's state."""

from __future__ import annotations

import torch
from torch import nn

MODES = ("minmax", "meanstd")


def rotation_6d(quaternion: torch.Tensor) -> torch.Tensor:
    """The first two columns ``[..., 6]`` of the rotation matrix of ``quaternion`` ``[..., 4]`` (x, y, z, w).

    ``q`` and ``-q`` give the same features, and nearby rotations nearby ones: robosuite
    returns its quaternions with ``w >= 0``, so an object near ``w = 0`` (Square's nut) flips
    between ``q`` and ``-q`` from one step to the next.

    Examples:
        >>> q = torch.tensor([0.6, 0.8, 0.0, 0.0])
        >>> torch.equal(rotation_6d(q), rotation_6d(-q)), rotation_6d(torch.tensor([0.0, 0.0, 0.0, 1.0])).tolist()
        (True, [1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    """
    x, y, z, w = (quaternion / quaternion.norm(dim=-1, keepdim=True).clamp(min=1e-8)).unbind(-1)
    return torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w),
                        2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w)], -1)


class Normalizer(nn.Module):
    """Maps features to a normalized space, ``(x - loc) / scale``, and back.

    ``"minmax"`` maps the data's range per feature to [-1, 1]; ``"meanstd"`` gives zero mean
    and unit variance. Features with (almost) no spread get ``scale = eps`` -> constant
    features normalize to 0. ``loc`` and ``scale`` are buffers, so they travel in the
    module's ``state_dict`` (and thus in checkpoints).

    With ``quaternions``, each of those 4-entry slices of the input is replaced by its
    :func:`rotation_6d` before normalizing, so ``normalize`` gives ``out_size = size + 2 *
    len(quaternions)`` features (and there is no ``denormalize``).

    Args:
        size: number of input features (the last dim).
        mode: ``"minmax"`` or ``"meanstd"``.
        eps: smallest scale.
        quaternions: start indices of (x, y, z, w) quaternions in the input.

    Examples:
        >>> import torch
        >>> norm = Normalizer(2).fit(torch.tensor([[0.0, 1.0], [2.0, 1.0]]))
        >>> norm.normalize(torch.tensor([[1.0, 1.0], [2.0, 1.0]])).tolist()
        [[0.0, 0.0], [1.0, 0.0]]
        >>> norm.denormalize(torch.tensor([[-1.0, 0.0]])).tolist()
        [[0.0, 1.0]]
        >>> Normalizer(5, quaternions=(1,)).out_size
        7
    """

    def __init__(self, size: int, mode: str = "minmax", eps: float = 1e-3, quaternions: tuple[int, ...] = ()):
        super().__init__()
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got mode={mode!r}")
        self.size, self.mode, self.eps = int(size), mode, float(eps)
        self.quaternions = tuple(sorted(int(q) for q in quaternions))
        for start, following in zip(self.quaternions, (*self.quaternions[1:], self.size)):
            if start < 0 or start + 4 > following:
                raise ValueError(f"quaternions={tuple(quaternions)}: the slice at {start} does not fit "
                                 f"in {self.size} features without overlapping the next one")
        self.out_size = self.size + 2 * len(self.quaternions)
        self.register_buffer("loc", torch.zeros(self.out_size))
        self.register_buffer("scale", torch.ones(self.out_size))

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The ``out_size`` features of inputs ``[..., size]`` (the inputs themselves without ``quaternions``)."""
        if not self.quaternions:
            return x
        parts, end = [], 0
        for start in self.quaternions:
            parts += [x[..., end:start], rotation_6d(x[..., start:start + 4])]
            end = start + 4
        return torch.cat([*parts, x[..., end:]], -1)

    @torch.no_grad()
    def fit(self, data: torch.Tensor) -> Normalizer:
        """Fits ``loc`` and ``scale`` on ``data`` of shape ``[..., size]``; returns self."""
        flat = self.features(data).reshape(-1, self.out_size).double()
        if self.mode == "minmax":
            low, high = flat.min(0).values, flat.max(0).values
            loc, scale = (high + low) / 2, (high - low) / 2
        else:
            loc, scale = flat.mean(0), flat.std(0, correction=0)
        self.loc.copy_(loc)
        self.scale.copy_(scale.clamp(min=self.eps))
        return self

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (self.features(x) - self.loc) / self.scale

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        if self.quaternions:
            raise ValueError(f"a normalizer with quaternions={self.quaternions} has no inverse")
        return x * self.scale + self.loc

    def config(self) -> dict:
        """The constructor arguments (JSON-able)."""
        return {"size": self.size, "mode": self.mode, "eps": self.eps,
                **({"quaternions": list(self.quaternions)} if self.quaternions else {})}

    def extra_repr(self) -> str:
        return f"size={self.size}, mode={self.mode!r}" + (f", quaternions={self.quaternions}" if self.quaternions else "")
