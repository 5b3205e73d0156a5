"""Delay-conditioned training samples (paper, Method A) from delay-free demonstrations.

A torchrl replay buffer holds the demonstrations, each episode followed by copies of its
last step flagged as padding; a :class:`~torchrl.data.SliceSampler` draws windows of
``max_delay + H`` steps that start at real steps (uniform over episodes, then over their
steps), and the :class:`DelayConditionedSamples` transform turns each window and a delay
``d`` drawn uniformly from ``min_delay..max_delay`` (``0..max_delay`` by default) into

- ``"observation"`` ``[B, O]``: the normalized observation at the window's start ``t``
  (``[B, To, O]``: ``o_{t-To+1} .. o_t`` for a policy with an observation history of
  ``To`` frames, the episode's first observation repeated before its start);
- ``("target", "actions")`` ``[B, H, A]``: normalized ``a_{t+d} .. a_{t+d+H-1}``, and
  ``("target", "is_pad")`` ``[B, H]``: the entries past the episode's end (they repeat its
  last action);
- ``("pending", "actions")`` ``[B, max_delay, A]``: normalized ``a_t .. a_{t+d-1}``,
  zero in the slots ``j >= d``; ``("pending", "mask")`` ``[B, max_delay]``: ``j < d``;
  ``("pending", "delay")`` ``[B, 1]``: ``d``.

With ``max_delay = 0`` these are the delay-free chunks a base policy trains on.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, ReplayBuffer, SliceSampler
from torchrl.envs.transforms import Transform

from rapac_rl.policies.normalizer import Normalizer


def pad_episodes(demos: TensorDictBase, pad: int, episode_key: str = "episode") -> TensorDict:
    """``observation``, ``action`` and episode id of each episode, then ``pad`` copies of its last step.

    The result has an ``"is_pad"`` entry ``[T']`` that is true on the copies. Episodes must
    be stored contiguously (as :func:`rapac_rl.data.load_demos` returns them).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> demos = TensorDict(observation=torch.zeros(3, 1), action=torch.arange(3.0).unsqueeze(-1),
        ...                    episode=torch.tensor([0, 0, 1]), batch_size=[3])
        >>> padded = pad_episodes(demos, 2)
        >>> padded["action"].squeeze(-1).tolist(), padded["is_pad"].tolist()
        ([0.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0], [False, False, True, True, False, True, True])
    """
    episodes = demos.get(episode_key)
    _, lengths = torch.unique_consecutive(episodes, return_counts=True)
    if lengths.numel() != torch.unique(episodes).numel():
        raise ValueError(f"episodes must be stored contiguously along {episode_key!r}")
    ends = lengths.cumsum(0)
    starts = ends - lengths
    index, is_pad = [], []
    for start, end in zip(starts.tolist(), ends.tolist()):
        index += [torch.arange(start, end), torch.full((pad,), end - 1)]
        is_pad += [torch.zeros(end - start, dtype=torch.bool), torch.ones(pad, dtype=torch.bool)]
    index = torch.cat(index)
    out = demos.select("observation", "action", episode_key)[index].to_tensordict()
    out.set("is_pad", torch.cat(is_pad))
    return out


def history_index(episode: torch.Tensor, frames: int) -> torch.Tensor:
    """Indices ``[T, frames]`` of ``o_{t-frames+1} .. o_t`` for flat steps of contiguous episodes ``[T]``.

    Before an episode's first step the index stays at that step (the first observation
    repeats, as :func:`rapac_rl.transforms.ObservationHistory` pads at a reset).

    Examples:
        >>> import torch
        >>> history_index(torch.tensor([0, 0, 0, 1, 1]), 2).tolist()
        [[0, 0], [0, 1], [1, 2], [3, 3], [3, 4]]
    """
    steps = torch.arange(episode.numel(), device=episode.device)
    starts = torch.ones_like(episode, dtype=torch.bool)
    starts[1:] = episode[1:] != episode[:-1]
    first = torch.cummax(torch.where(starts, steps, 0), 0).values
    index = steps.unsqueeze(-1) - torch.arange(frames - 1, -1, -1, device=episode.device)
    return torch.maximum(index, first.unsqueeze(-1))


def delay_conditioned(
    actions: torch.Tensor, is_pad: torch.Tensor, delay: torch.Tensor, horizon: int, slots: int
) -> dict[str, torch.Tensor]:
    """Target, pending actions and masks from windows ``actions`` ``[B, L, A]`` and delays ``[B]``.

    Examples:
        >>> import torch
        >>> window = torch.arange(4.0).reshape(1, 4, 1)  # a_t .. a_{t+3}
        >>> out = delay_conditioned(window, torch.zeros(1, 4, dtype=torch.bool), torch.tensor([1]), 2, 2)
        >>> out["target"].squeeze(-1).tolist(), out["pending"].squeeze(-1).tolist(), out["mask"].tolist()
        ([[1.0, 2.0]], [[0.0, 0.0]], [[True, False]])
    """
    steps = torch.arange(horizon, device=actions.device)
    index = delay.unsqueeze(-1) + steps
    target = actions.gather(-2, index.unsqueeze(-1).expand(*index.shape, actions.shape[-1]))
    mask = torch.arange(slots, device=actions.device) < delay.unsqueeze(-1)
    pending = torch.where(mask.unsqueeze(-1), actions[..., :slots, :], torch.zeros_like(actions[..., :slots, :]))
    return {"target": target, "target_is_pad": is_pad.gather(-1, index), "pending": pending, "mask": mask}


class DelayConditionedSamples(Transform):
    """Replay-buffer transform: windows of ``max_delay + H`` steps -> delay-conditioned samples.

    Reads the flat ``[B * (max_delay + H)]`` batch a :class:`~torchrl.data.SliceSampler`
    returns (keys ``observation``, ``action``, ``is_pad``), draws ``d`` uniformly in
    ``min_delay..max_delay`` per window, and returns a ``[B]`` tensordict with the keys listed in
    :mod:`rapac_rl.data.samples`. Actions (pending ones after normalization, so empty slots
    are exactly 0) and observations are normalized with the base policy's normalizers.

    Args:
        horizon: H.
        max_delay: pending slots and largest delay drawn.
        obs_norm, action_norm: the base policy's normalizers.
        generator: draws the delays.
        min_delay: the smallest delay drawn.
    """

    def __init__(
        self,
        horizon: int,
        max_delay: int,
        obs_norm: Normalizer,
        action_norm: Normalizer,
        generator: torch.Generator | None = None,
        min_delay: int = 0,
    ):
        super().__init__(in_keys=["observation", "action", "is_pad"], out_keys=[])
        if not 0 <= min_delay <= max_delay:
            raise ValueError(f"min_delay={min_delay} must be in 0..max_delay={max_delay}")
        self.horizon, self.max_delay, self.min_delay = int(horizon), int(max_delay), int(min_delay)
        self.obs_norm, self.action_norm, self.generator = obs_norm, action_norm, generator

    @property
    def window(self) -> int:
        return self.max_delay + self.horizon

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        batch = tensordict.reshape(-1, self.window)
        delay = torch.randint(self.min_delay, self.max_delay + 1, batch.shape[:1], generator=self.generator)
        actions = self.action_norm.normalize(batch.get("action"))
        out = delay_conditioned(actions, batch.get("is_pad"), delay, self.horizon, self.max_delay)
        return TensorDict(
            {
                "observation": self.obs_norm.normalize(batch.get("observation")[:, 0]),
                "target": {"actions": out["target"], "is_pad": out["target_is_pad"]},
                "pending": {"actions": out["pending"], "mask": out["mask"], "delay": delay.unsqueeze(-1)},
            },
            batch_size=batch.shape[:1],
        )


def sample_buffer(
    demos: TensorDictBase,
    horizon: int,
    max_delay: int,
    batch_size: int,
    obs_norm: Normalizer,
    action_norm: Normalizer,
    generator: torch.Generator | None = None,
    obs_horizon: int = 1,
    min_delay: int = 0,
) -> ReplayBuffer:
    """A replay buffer whose ``sample()`` returns ``batch_size`` delay-conditioned samples.

    Args:
        demos: flat demonstration steps ``[T]`` with ``observation``, ``action`` (the
            executed actions) and ``episode``, episodes contiguous.
        horizon, max_delay: H and d_max (0 for the delay-free chunks of a base policy).
        batch_size: samples per batch.
        obs_norm, action_norm: the base policy's normalizers.
        generator: seeds the slices and the delays.
        obs_horizon: observation frames per sample; above 1 each step's observation is
            replaced by its history (:func:`history_index`) before the buffer is filled.
        min_delay: the smallest delay drawn (a delay-distribution ablation; default 0).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from rapac_rl.policies.normalizer import Normalizer
        >>> demos = TensorDict(observation=torch.randn(30, 3), action=torch.randn(30, 2),
        ...                    episode=torch.arange(30) // 10, batch_size=[30])
        >>> rb = sample_buffer(demos, 8, 4, 16, Normalizer(3), Normalizer(2))
        >>> batch = rb.sample()
        >>> batch["target", "actions"].shape, batch["pending", "mask"].shape
        (torch.Size([16, 8, 2]), torch.Size([16, 4]))
    """
    window = max_delay + horizon
    if obs_horizon > 1:
        demos = demos.select("observation", "action", "episode").to_tensordict()
        demos.set("observation", demos.get("observation")[history_index(demos.get("episode"), obs_horizon)])
    padded = pad_episodes(demos, window - 1)
    rb = ReplayBuffer(
        storage=LazyTensorStorage(padded.shape[0]),
        sampler=SliceSampler(slice_len=window, traj_key="episode", strict_length=True,
                             cache_values=True, truncated_key=None),
        batch_size=batch_size * window,
        transform=DelayConditionedSamples(horizon, max_delay, obs_norm, action_norm, generator, min_delay),
        generator=generator,
    )
    rb.extend(padded)
    return rb
