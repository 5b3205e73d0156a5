"""A model-based chunking policy for Pendulum-v1: the default until learned policies land."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

# gymnasium Pendulum-v1: thddot = 3 g / (2 l) sin(th) + 3 / (m l^2) u, theta = 0 upright
_G_TERM, _U_TERM, _DT, _MAX_SPEED, _MAX_TORQUE = 15.0, 3.0, 0.05, 8.0, 2.0


def pendulum_step(theta: torch.Tensor, speed: torch.Tensor, torque: torch.Tensor):
    """One step of Pendulum-v1's dynamics (the same equations as gymnasium's)."""
    torque = torque.clamp(-_MAX_TORQUE, _MAX_TORQUE)
    speed = (speed + (_G_TERM * torch.sin(theta) + _U_TERM * torque) * _DT).clamp(-_MAX_SPEED, _MAX_SPEED)
    return theta + speed * _DT, speed


def swing_up_torque(theta: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
    """Energy pumping far from upright, a PD balance near it."""
    angle = torch.remainder(theta + math.pi, 2 * math.pi) - math.pi
    energy = 0.5 * speed**2 + _G_TERM * torch.cos(angle)
    pump = _MAX_TORQUE * torch.sign(speed * (_G_TERM - energy))
    pump = torch.where(speed == 0, torch.full_like(speed, _MAX_TORQUE), pump)
    balance = (-10.0 * angle - 2.0 * speed).clamp(-_MAX_TORQUE, _MAX_TORQUE)
    return torch.where(torch.cos(angle) > 0.85, balance, pump)


class PendulumChunkPlanner(TensorDictModuleBase):
    """Plans a chunk of ``horizon`` torques by simulating a swing-up controller on the model.

    It is exact about the dynamics but blind to the executed-action noise, so its open-loop
    chunks drift: the longer a chunk runs before the next one, the worse it gets.

    Args:
        horizon: actions per chunk.
        pending_aware: first roll the model through the pending actions (which will run
            while the request is in flight), so that the chunk starts from the predicted
            state at its arrival: the model-based analogue of RAPAC's conditioning. Use it
            with ``alignment="response"``; pending-blind plans with ``"request"`` (Naive).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> planner = PendulumChunkPlanner(horizon=4)
        >>> td = TensorDict({"observation": torch.tensor([[1.0, 0.0, 0.0]])}, batch_size=[1])
        >>> planner(td)["action_chunk"].shape
        torch.Size([1, 4, 1])
    """

    def __init__(self, horizon: int, pending_aware: bool = False):
        super().__init__()
        self.horizon, self.pending_aware = horizon, pending_aware
        self.in_keys = ["observation"] + ([("pending", "actions"), ("pending", "mask")] if pending_aware else [])
        self.out_keys = ["action_chunk"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = tensordict.get("observation")
        theta, speed = torch.atan2(obs[..., 1], obs[..., 0]), obs[..., 2]
        if self.pending_aware:
            pending = tensordict.get(("pending", "actions"))[..., 0]
            valid = tensordict.get(("pending", "mask"))
            for j in range(pending.shape[-1]):
                stepped = pendulum_step(theta, speed, pending[..., j])
                theta = torch.where(valid[..., j], stepped[0], theta)
                speed = torch.where(valid[..., j], stepped[1], speed)
        torques = []
        for _ in range(self.horizon):
            torque = swing_up_torque(theta, speed)
            torques.append(torque)
            theta, speed = pendulum_step(theta, speed, torque)
        return tensordict.set("action_chunk", torch.stack(torques, -1).unsqueeze(-1))
