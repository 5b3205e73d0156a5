"""The last few observations as one entry, for policies that condition on an observation history."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Composite
from torchrl.envs.transforms import Transform


class ObservationHistory(Transform):
    """Writes ``out_key`` ``[*B, frames, *obs]``: the last ``frames`` observations, oldest first.

    After a reset (of the whole env, or of the copies flagged in ``"_reset"``) the reset
    observation fills every frame, as training pads an episode's start
    (:func:`rapac_rl.data.samples.history_index`). The history lives in the tensordict
    (declared in the observation spec), so batched envs and collectors need nothing else.
    Place it next to the env, before a :class:`~rapac_rl.transforms.DelayedActionChunk`,
    so the policy sees the history at each request step. torchrl's ``CatFrames`` does the
    same with an extra frame dimension, but fails to find its parent when its ``Compose``
    sits inside another ``Compose`` (as with A2C2's correction beside it, torchrl 0.14).

    Args:
        frames: observations in the history (the current one included).
        in_key: the observation.
        out_key: where the history is written.

    Examples:
        >>> import torch
        >>> from torchrl.envs import GymEnv, TransformedEnv
        >>> env = TransformedEnv(GymEnv("Pendulum-v1"), ObservationHistory(2))
        >>> rollout = env.rollout(3)
        >>> rollout["observation_history"].shape
        torch.Size([3, 2, 3])
        >>> torch.equal(rollout["observation_history"][1:, 0], rollout["observation"][:-1])
        True
    """

    def __init__(self, frames: int, in_key: NestedKey = "observation", out_key: NestedKey = "observation_history"):
        if frames < 1:
            raise ValueError(f"ObservationHistory needs frames >= 1, got frames={frames}")
        super().__init__(in_keys=[in_key], out_keys=[out_key])
        self.frames = int(frames)

    def _fresh(self, obs: torch.Tensor, dims: int) -> torch.Tensor:
        """``frames`` copies of ``obs`` along a new dimension after the ``dims`` batch dimensions."""
        obs = obs.unsqueeze(dims)
        return obs.expand(*obs.shape[:dims], self.frames, *obs.shape[dims + 1:]).clone()

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        dims = tensordict_reset.ndim
        history = self._fresh(tensordict_reset.get(self.in_keys[0]), dims)
        reset = None if tensordict is None else tensordict.get("_reset", None)
        old = None if tensordict is None else tensordict.get(self.out_keys[0], None)
        if reset is not None and old is not None and not reset.all():
            keep = ~reset.reshape(*tensordict_reset.shape, *(1,) * (history.ndim - dims))
            history = torch.where(keep, old, history)
        return tensordict_reset.set(self.out_keys[0], history)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        dims = next_tensordict.ndim
        obs = next_tensordict.get(self.in_keys[0])
        history = tensordict.get(self.out_keys[0], None)
        if history is None:
            return next_tensordict.set(self.out_keys[0], self._fresh(obs, dims))
        return next_tensordict.set(self.out_keys[0], torch.cat([history[(slice(None),) * dims + (slice(1, None),)],
                                                                obs.unsqueeze(dims)], dims))

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        spec = observation_spec[self.in_keys[0]]
        dims = len(observation_spec.shape)
        observation_spec[self.out_keys[0]] = spec.clone().unsqueeze(dims).expand(
            *spec.shape[:dims], self.frames, *spec.shape[dims:])
        return observation_spec

    def __repr__(self) -> str:
        return f"{type(self).__name__}(frames={self.frames}, in_key={self.in_keys[0]!r}, out_key={self.out_keys[0]!r})"
