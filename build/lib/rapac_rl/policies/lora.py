"""LoRA adapters on the linear projections of a frozen base net (flow mixer or diffusion transformer).

:class:`LoRALinear` is a small direct implementation rather than peft's LoRA layer. Through
peft, RAPAC's unmerged chunk cost 1.4-2.6x the base's; most of that came from the order
in which the adapter was evaluated and from peft's per-call Python, not from the
adapter's size. docs/benchmarks.md, "Inference cost", has the measurements. State-dict
names are peft's (``<layer>.base_layer.weight``, ``<layer>.lora_A.default.weight``,
``<layer>.lora_B.default.weight``), so checkpoints are the same either way.
"""

from __future__ import annotations

import contextlib
import copy
import math
from collections.abc import Iterator
from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F

#: peft's name for the single adapter, kept in the state-dict names.
ADAPTER = "default"


@dataclass(frozen=True)
class LoRAConfig:
    """Paper, Implementation Details: rank 16, alpha 16, dropout 0.05.

    ``targets`` names the adapted linears by attribute name; ``None`` means the base
    policy's own ``lora_targets`` (every projection of its net), which
    :class:`~rapac_rl.policies.RAPACActor` fills in.
    """

    rank: int = 16
    alpha: int = 16
    dropout: float = 0.05
    targets: tuple[str, ...] | None = None

    def to_dict(self) -> dict:
        return {**asdict(self), "targets": None if self.targets is None else list(self.targets)}

    @classmethod
    def from_dict(cls, data: dict) -> LoRAConfig:
        targets = data.get("targets")
        return cls(**{**data, "targets": None if targets is None else tuple(targets)})


class LoRALinear(nn.Module):
    """A frozen :class:`~torch.nn.Linear` plus an unmerged low-rank update.

    ``y = W x + b + (alpha / r) B A dropout(x)``, with ``A`` ``[r, in]`` initialized like
    a linear layer and ``B`` ``[out, r]`` initialized at zero, so a fresh adapter changes
    nothing. The factors stay separate from ``W``. With ``enabled = False`` the layer runs
    ``base_layer`` alone, which is the frozen layer's output bit for bit.

    Outside training (no dropout) the update is evaluated in whichever association order
    costs fewer multiply-adds for the input at hand: ``B (A x)`` costs ``rows r (in + out)``
    and ``(W + (alpha/r) B A) x`` costs ``r in out`` on top of the base layer. The second
    order wins on the mixer's token-mixing layers (``in`` or ``out`` is the horizon, 8,
    so ``r >= min(in, out)``) and on large batches. It is built again from ``A`` and ``B``
    at every call, so nothing is merged. Both orders give the same function; they can
    differ in the last bits of the float rounding. ``compose_factors = False`` always
    uses ``B (A x)``.

    A sampler that calls the net many times per chunk (Euler or denoising steps) runs
    inside :func:`composed_weights`: there each adapted layer uses the composed weight
    ``W + (alpha/r) B A``, which it keeps between chunks and builds again only when
    ``W``, ``A`` or ``B`` changed (an optimizer step, a loaded state dict). The factors
    stay separate parameters and ``enabled = False`` still runs the frozen layer alone, so
    nothing is merged; an adapted layer then costs what a merged one does, for one extra
    ``[out, in]`` tensor of memory.

    Examples:
        >>> import torch
        >>> layer = LoRALinear(torch.nn.Linear(4, 3), rank=2, alpha=2)
        >>> _ = torch.nn.init.normal_(layer.lora_B.default.weight)
        >>> x = torch.randn(5, 4)
        >>> layer.enabled = False
        >>> torch.equal(layer(x), layer.base_layer(x))
        True
        >>> layer.enabled = True
        >>> merged = layer.merged()
        >>> torch.allclose(layer(x), merged(x), atol=1e-6)
        True
    """

    compose_factors: bool = True

    def __init__(self, base: nn.Linear, rank: int = 16, alpha: float = 16, dropout: float = 0.0):
        super().__init__()
        self.base_layer = base
        self.in_features, self.out_features = base.in_features, base.out_features
        self.rank, self.scaling = int(rank), alpha / rank
        kw = {"device": base.weight.device, "dtype": base.weight.dtype}
        self.lora_A = nn.ModuleDict({ADAPTER: nn.Linear(self.in_features, self.rank, bias=False, **kw)})
        self.lora_B = nn.ModuleDict({ADAPTER: nn.Linear(self.rank, self.out_features, bias=False, **kw)})
        self.lora_dropout = nn.ModuleDict({ADAPTER: nn.Dropout(dropout) if dropout > 0 else nn.Identity()})
        nn.init.kaiming_uniform_(self.lora_A[ADAPTER].weight, a=math.sqrt(5))
        nn.init.zeros_(self.lora_B[ADAPTER].weight)
        self.enabled = True
        self.composed: torch.Tensor | None = None  # W + sBA while in composed_weights()
        self._cache: tuple[tuple, torch.Tensor] | None = None  # (factor versions, W + sBA)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        base = self.base_layer
        if not self.enabled:
            return base(x)
        if self.composed is not None:
            return F.linear(x, self.composed, base.bias)
        a, b = self.lora_A[ADAPTER].weight, self.lora_B[ADAPTER].weight
        if self.training:  # peft's formula, dropout on the adapter's input only
            return base(x) + F.linear(F.linear(self.lora_dropout[ADAPTER](x), a), b) * self.scaling
        n_in, n_out = self.in_features, self.out_features
        if self.compose_factors and (x.numel() // n_in) * (n_in + n_out) >= n_in * n_out:
            return F.linear(x, self.composed_weight(), base.bias)
        return F.linear(x, base.weight, base.bias).add_(F.linear(F.linear(x, a), b), alpha=self.scaling)

    def cached_composed_weight(self) -> torch.Tensor:
        """:meth:`composed_weight`, reused while none of ``W``, ``A``, ``B`` has changed."""
        modules = self._modules  # plain dict lookups: this runs once per layer and chunk
        w = modules["base_layer"]._parameters["weight"]
        a = modules["lora_A"]._modules[ADAPTER]._parameters["weight"]
        b = modules["lora_B"]._modules[ADAPTER]._parameters["weight"]
        key = (w._version, a._version, b._version, w.data_ptr(), a.data_ptr(), b.data_ptr())
        cache = self._cache
        if cache is None or cache[0] != key:
            cache = self._cache = (key, self.composed_weight())
        return cache[1]

    def composed_weight(self) -> torch.Tensor:
        """``W + (alpha / r) B A``, ``[out, in]`` (a new tensor; ``W`` is untouched)."""
        return torch.addmm(self.base_layer.weight, self.lora_B[ADAPTER].weight, self.lora_A[ADAPTER].weight,
                           alpha=self.scaling)

    def merged(self) -> nn.Linear:
        """A plain linear layer with the update folded in: ``W + (alpha / r) B A`` (a copy)."""
        base = self.base_layer
        layer = nn.Linear(self.in_features, self.out_features, bias=base.bias is not None,
                          device=base.weight.device, dtype=base.weight.dtype)
        with torch.no_grad():
            layer.weight.copy_(self.composed_weight())
            if base.bias is not None:
                layer.bias.copy_(base.bias)
        return layer.train(self.training).requires_grad_(False)

    def extra_repr(self) -> str:
        return f"rank={self.rank}, scaling={self.scaling:g}, enabled={self.enabled}"


def add_lora(net: nn.Module, config: LoRAConfig) -> nn.Module:
    """Wraps ``net``'s target linears in unmerged :class:`LoRALinear` adapters, in place, and freezes the rest.

    Targets are matched by attribute name (``"token_fc1"`` adapts every block's
    ``token_fc1``), as peft's ``target_modules`` does. Returns ``net``; only its ``lora_A``
    / ``lora_B`` parameters then require grad.
    """
    if config.targets is None:
        raise ValueError("LoRAConfig.targets is None: name the linears to adapt (RAPACActor uses the base's "
                         "lora_targets)")
    targets = set(config.targets)
    found = 0
    for module in list(net.modules()):
        for name, child in list(module.named_children()):
            if name in targets and type(child) is nn.Linear:
                setattr(module, name, LoRALinear(child, config.rank, config.alpha, config.dropout))
                found += 1
    if targets and not found:
        raise ValueError(f"none of the LoRA targets {sorted(targets)} is a linear layer of {type(net).__name__}")
    for name, param in net.named_parameters():
        param.requires_grad_(is_lora_name(name))
    return net


def is_lora_name(name: str) -> bool:
    return ".lora_A." in name or ".lora_B." in name


def lora_layers(net: nn.Module) -> list[LoRALinear]:
    """The adapter-carrying layers of ``net``."""
    return [m for m in net.modules() if isinstance(m, LoRALinear)]


@contextlib.contextmanager
def composed_weights(layers: list[LoRALinear]) -> Iterator[None]:
    """Within the block, each of ``layers`` (enabled, in eval mode) runs as one linear with ``W + (alpha/r) B A``.

    For the many net calls of one sampled chunk, without gradients. Layers in training
    mode (dropout), disabled ones and ``compose_factors = False`` keep their own path.
    """
    if torch.is_grad_enabled():
        raise RuntimeError("composed_weights is for inference; run it under torch.no_grad()")
    active = [layer for layer in layers if layer.enabled and not layer.training] if LoRALinear.compose_factors else []
    # object.__setattr__: nn.Module's own costs more than the rest of this per layer and chunk
    for layer in active:
        object.__setattr__(layer, "composed", layer.cached_composed_weight())
    try:
        yield
    finally:
        for layer in active:
            object.__setattr__(layer, "composed", None)


def set_lora_enabled(net: nn.Module, enabled: bool) -> None:
    """Switches every adapter of ``net`` on or off (off: each layer runs its frozen base layer only)."""
    for layer in lora_layers(net):
        layer.enabled = bool(enabled)


def lora_state_dict(net: nn.Module) -> dict:
    """The adapter weights of ``net`` (names as in ``net.state_dict()``)."""
    return {k: v for k, v in net.state_dict().items() if is_lora_name(k)}


def merge_lora(net: nn.Module) -> nn.Module:
    """A copy of ``net`` with every :class:`LoRALinear` replaced by its :meth:`~LoRALinear.merged` linear."""
    net = copy.deepcopy(net)
    for module in list(net.modules()):
        for name, child in list(module.named_children()):
            if isinstance(child, LoRALinear):
                setattr(module, name, child.merged())
    return net
