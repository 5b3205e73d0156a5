"""The last few observations as one entry, for policies that condition on an observation history."""

from __future__ import annotations

from tensordict.utils import NestedKey
from torchrl.envs.transforms import CatFrames, Compose, ExcludeTransform, UnsqueezeTransform

_FRAME_KEY = "_observation_frame"


class ObservationHistory(Compose):
    """Writes ``out_key`` ``[*B, frames, *obs]``: the last ``frames`` observations, oldest first.

    torchrl's :class:`~torchrl.envs.transforms.CatFrames` on the observation with a new
    frame dimension (a :class:`~torchrl.envs.transforms.Compose` of three transforms). After a reset (of the whole env or of some copies) the reset
    observation fills every frame, as training pads an episode's start. Place it next to
    the env, before a :class:`~rapac_rl.transforms.DelayedActionChunk`, so the policy sees
    the history at each request step.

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
        super().__init__(
            UnsqueezeTransform(-2, in_keys=[in_key], out_keys=[_FRAME_KEY]),
            CatFrames(N=frames, dim=-2, in_keys=[_FRAME_KEY], out_keys=[out_key], padding="same"),
            ExcludeTransform(_FRAME_KEY),
        )
