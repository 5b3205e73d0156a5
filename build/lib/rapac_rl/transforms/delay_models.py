"""Inference-delay models: how many control steps each chunk request takes to come back."""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence

import torch


class DelayModel(abc.ABC):
    """Samples one delay (in control steps) per request and per environment.

    ``max_value`` is the largest delay the model can produce; the executor checks it
    against its ``max_delay`` at construction, and every sampled value at run time.
    """

    max_value: int

    @abc.abstractmethod
    def sample(self, n: int, generator: torch.Generator) -> torch.Tensor:
        """Returns ``n`` delays as an int64 tensor."""


class FixedDelay(DelayModel):
    """Every request takes ``d`` control steps.

    Examples:
        >>> FixedDelay(3).sample(4, torch.Generator().manual_seed(0))
        tensor([3, 3, 3, 3])
    """

    def __init__(self, d: int):
        if int(d) != d or d < 0:
            raise ValueError(f"FixedDelay needs a non-negative integer delay, got d={d!r}")
        self.d = int(d)
        self.max_value = self.d

    def sample(self, n: int, generator: torch.Generator) -> torch.Tensor:
        return torch.full((n,), self.d, dtype=torch.int64)

    def __repr__(self) -> str:
        return f"FixedDelay({self.d})"


class UniformDelay(DelayModel):
    """Delays drawn uniformly from the integers ``lo .. hi`` (both included).

    Examples:
        >>> UniformDelay(1, 3).sample(5, torch.Generator().manual_seed(0)).tolist()
        [3, 1, 3, 1, 2]
    """

    def __init__(self, lo: int, hi: int):
        if int(lo) != lo or int(hi) != hi or not 0 <= lo <= hi:
            raise ValueError(f"UniformDelay needs integers 0 <= lo <= hi, got lo={lo!r}, hi={hi!r}")
        self.lo, self.hi = int(lo), int(hi)
        self.max_value = self.hi

    def sample(self, n: int, generator: torch.Generator) -> torch.Tensor:
        return torch.randint(self.lo, self.hi + 1, (n,), generator=generator)

    def __repr__(self) -> str:
        return f"UniformDelay({self.lo}, {self.hi})"


class TraceDelay(DelayModel):
    """Delays resampled from measured round-trip latencies.

    Each latency (seconds) becomes ``ceil(latency / control_period)`` control steps: a
    response that lands during step ``t + k - 1`` is first usable at step ``t + k``.

    Args:
        latencies_s: measured round-trip latencies in seconds.
        control_period_s: duration of one control step in seconds (1 / control rate).

    Examples:
        >>> trace = TraceDelay([0.012, 0.048, 0.051, 0.090], control_period_s=1 / 30)
        >>> trace.steps.tolist(), trace.max_value
        ([1, 2, 2, 3], 3)
    """

    def __init__(self, latencies_s: Sequence[float], control_period_s: float):
        latencies = torch.as_tensor(list(latencies_s), dtype=torch.float64)
        if latencies.numel() == 0:
            raise ValueError("TraceDelay needs at least one latency")
        if not torch.isfinite(latencies).all() or (latencies < 0).any():
            bad = latencies[~torch.isfinite(latencies) | (latencies < 0)][0].item()
            raise ValueError(f"TraceDelay latencies must be finite and >= 0, got {bad}")
        if not control_period_s > 0 or not math.isfinite(control_period_s):
            raise ValueError(f"control_period_s must be > 0, got {control_period_s!r}")
        # The small tolerance keeps a latency of exactly k periods at k steps despite rounding.
        self.steps = torch.ceil(latencies / control_period_s - 1e-9).clamp(min=0).to(torch.int64)
        self.control_period_s = float(control_period_s)
        self.max_value = int(self.steps.max())

    def sample(self, n: int, generator: torch.Generator) -> torch.Tensor:
        return self.steps[torch.randint(len(self.steps), (n,), generator=generator)]

    def __repr__(self) -> str:
        return f"TraceDelay({len(self.steps)} latencies, control_period_s={self.control_period_s})"


def as_delay_model(delay: int | DelayModel) -> DelayModel:
    """An int becomes a :class:`FixedDelay`; a delay model passes through."""
    if isinstance(delay, DelayModel):
        return delay
    if isinstance(delay, int) and not isinstance(delay, bool):
        return FixedDelay(delay)
    raise TypeError(f"delay must be an int or a DelayModel, got {delay!r}")
