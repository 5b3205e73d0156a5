"""The few-step optimisation loop the policy tests share."""

from collections.abc import Callable, Iterable

import torch


def fit(params: Iterable[torch.nn.Parameter], loss_fn: Callable[[], torch.Tensor], steps: int, lr: float,
        optimizer: type[torch.optim.Optimizer] = torch.optim.Adam) -> list[float]:
    """Takes ``steps`` optimizer steps on ``loss_fn()`` and returns the losses."""
    opt = optimizer(params, lr)
    losses = []
    for _ in range(steps):
        loss = loss_fn()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    return losses
