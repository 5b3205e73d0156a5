"""An exponential moving average of parameters during training, with Diffusion Policy's warm-up."""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator

import torch
from torch import nn


class EMA:
    """Keeps ``shadow = decay * shadow + (1 - decay) * param`` for each of ``params``.

    The decay warms up as in Diffusion Policy's EMA: ``1 - (1 + n) ** -power`` after ``n``
    updates (0 at the first: the shadow starts as a copy), capped at ``max_decay``. Inside
    ``with ema.applied():`` the parameters hold the averages (to save or evaluate them);
    on exit they get their trained values back.

    Args:
        params: the trained parameters.
        power: the warm-up exponent (0.75: about 0.994 after 1000 updates).
        max_decay: the cap.

    Examples:
        >>> import torch
        >>> layer = torch.nn.Linear(2, 1)
        >>> ema = EMA(layer.parameters())
        >>> with torch.no_grad():
        ...     _ = layer.weight.fill_(1.0)
        >>> for _ in range(2):
        ...     ema.update()
        >>> with ema.applied():
        ...     round(layer.weight[0, 0].item(), 3)
        1.0
    """

    def __init__(self, params: Iterable[nn.Parameter], power: float = 0.75, max_decay: float = 0.9999):
        self.params = list(params)
        self.power, self.max_decay = float(power), float(max_decay)
        self.shadow = [p.detach().clone() for p in self.params]
        self.updates = 0

    def decay(self) -> float:
        """The decay of the next update."""
        if self.updates == 0:
            return 0.0
        return min(self.max_decay, 1 - (1 + self.updates) ** -self.power)

    @torch.no_grad()
    def update(self) -> None:
        """Moves every average toward its parameter's current value."""
        weight = 1 - self.decay()
        for average, param in zip(self.shadow, self.params):
            average.lerp_(param.detach(), weight)
        self.updates += 1

    @contextlib.contextmanager
    def applied(self) -> Iterator[None]:
        """Within the block the parameters hold the averages."""
        trained = [p.detach().clone() for p in self.params]
        self._copy(self.shadow)
        try:
            yield
        finally:
            self._copy(trained)

    @torch.no_grad()
    def _copy(self, values: list[torch.Tensor]) -> None:
        for param, value in zip(self.params, values):
            param.copy_(value)

    def state_dict(self) -> dict:
        """Plain tensors and numbers (for ``torch.load(weights_only=True)``)."""
        return {"updates": self.updates, "shadow": [s.clone() for s in self.shadow]}

    def load_state_dict(self, state: dict) -> None:
        self.updates = int(state["updates"])
        for average, value in zip(self.shadow, state["shadow"], strict=True):
            average.copy_(value)
