"""Gaussian noise on every executed action, as RTC's benchmark adds it."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey

from rapac_rl.transforms.seeding import SeededTransform


class ActionNoise(SeededTransform):
    """Adds ``N(0, std^2)`` to the action before the base env executes it.

    The noise is drawn from the transform's own generator, seeded by ``env.set_seed``.
    Place it next to the base env, inside any executor, so that the executor's queue holds
    the policy's actions and the noise perturbs only what runs.

    Examples:
        >>> from torchrl.envs import GymEnv, TransformedEnv
        >>> env = TransformedEnv(GymEnv("Pendulum-v1"), ActionNoise(std=0.1))
        >>> _ = env.set_seed(0)
        >>> env.rollout(3)["action"].shape
        torch.Size([3, 1])
    """

    seed_salt = 0xA0_0015E

    def __init__(self, std: float, action_key: NestedKey = "action"):
        if not std >= 0:
            raise ValueError(f"ActionNoise needs std >= 0, got std={std!r}")
        super().__init__(in_keys_inv=[action_key], out_keys_inv=[action_key])
        self.std = float(std)

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.std == 0:
            return tensordict
        key = self.in_keys_inv[0]
        action = tensordict.get(key)
        noise = torch.randn(action.shape, generator=self.generator, dtype=action.dtype)
        return tensordict.set(key, action + self.std * noise.to(action.device))
