"""Gymnasium tasks through torchrl's ``GymEnv``, with a success entry where the task has none."""

from __future__ import annotations

import functools
import math

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical
from torchrl.envs import Compose, EnvBase, GymEnv, SerialEnv, Transform, TransformedEnv

from rapac_rl.transforms import ActionNoise


class PendulumUpright(Transform):
    """``"success"``: the pendulum is within ``max_angle`` radians of upright.

    An episode's success is this entry at its last step: swung up and still balanced when
    the 200-step time limit ends it.
    """

    def __init__(self, max_angle: float = 0.3):
        super().__init__(in_keys=["observation"], out_keys=["success"])
        self.min_cos = math.cos(max_angle)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        cos = next_tensordict.get("observation")[..., :1]
        return next_tensordict.set("success", cos > self.min_cos)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec):
        observation_spec["success"] = Categorical(
            2, shape=(*observation_spec.shape, 1), dtype=torch.bool, device=observation_spec.device
        )
        return observation_spec


GYM_TASKS = {"Pendulum-v1": PendulumUpright}


def make_gym_env(task: str, num_envs: int = 1, seed: int | None = None, action_noise: float = 0.0) -> EnvBase:
    """A gymnasium task as a torchrl env: ``num_envs`` copies in a ``SerialEnv``.

    Args:
        task: a key of ``GYM_TASKS`` (e.g. ``"Pendulum-v1"``).
        num_envs: copies stepped together; 1 gives an unbatched env.
        seed: seeds the env (and the noise) when given.
        action_noise: std of Gaussian noise added to every executed action.

    Examples:
        >>> env = make_gym_env("Pendulum-v1", num_envs=2, seed=0)
        >>> env.rollout(3)["next", "success"].shape
        torch.Size([2, 3, 1])
    """
    if task not in GYM_TASKS:
        raise ValueError(f"unknown gym task {task!r}; known: {sorted(GYM_TASKS)}")
    single = functools.partial(GymEnv, task)
    base = single() if num_envs == 1 else SerialEnv(num_envs, single)
    env = TransformedEnv(base, Compose(ActionNoise(action_noise), GYM_TASKS[task]()))
    if seed is not None:
        env.set_seed(seed)
    return env
