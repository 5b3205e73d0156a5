"""A2C2: a per-step residual correction of the queued base action, on the robot side.

The head sees the latest observation, the base action the executor is about to run and
that action's index in its chunk (as sin/cos features), and adds a residual. It runs as a
torchrl transform inside the executor: ``Compose(A2C2Correction(...), DelayedActionChunk(...))``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.envs.transforms import Transform

from rapac_rl.data.samples import history_index, pad_episodes
from rapac_rl.policies.generator_actor import ChunkGenerator, GeneratorActor
from rapac_rl.policies.normalizer import Normalizer


@dataclass(frozen=True)
class A2C2Config:
    """Shape of an :class:`A2C2Head`."""

    obs_dim: int
    action_dim: int
    horizon: int = 8
    hidden: int = 256
    layers: int = 2
    frequencies: int = 2

    def to_dict(self) -> dict:
        return asdict(self)


def position_features(index: torch.Tensor, horizon: int, frequencies: int) -> torch.Tensor:
    """``sin`` / ``cos`` of ``2 pi f k / H`` for ``f = 1..frequencies``: ``[*B, 2 F]`` from ``k`` ``[*B, 1]``."""
    f = torch.arange(1, frequencies + 1, device=index.device, dtype=torch.float32)
    angles = 2 * math.pi * index.to(torch.float32) * f / horizon
    return torch.cat([angles.sin(), angles.cos()], -1)


class A2C2Head(nn.Module):
    """MLP: (normalized observation, normalized base action, position) -> normalized residual.

    The last layer starts at zero, so an untrained head leaves the base actions unchanged.

    Examples:
        >>> import torch
        >>> head = A2C2Head(A2C2Config(obs_dim=3, action_dim=2))
        >>> head(torch.randn(5, 3), torch.randn(5, 2), torch.zeros(5, 1, dtype=torch.long)).shape
        torch.Size([5, 2])
    """

    def __init__(self, config: A2C2Config):
        super().__init__()
        self.config = c = config
        layers, width = [], c.obs_dim + c.action_dim + 2 * c.frequencies
        for _ in range(c.layers):
            layers += [nn.Linear(width, c.hidden), nn.Mish()]
            width = c.hidden
        last = nn.Linear(width, c.action_dim)
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)
        self.mlp = nn.Sequential(*layers, last)

    def forward(self, obs: torch.Tensor, action: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        c = self.config
        return self.mlp(torch.cat([obs, action, position_features(index, c.horizon, c.frequencies)], -1))


class A2C2Correction(Transform):
    """Adds the head's residual to the action the executor chose, before the base env runs it.

    Place it before the executor in a :class:`~torchrl.envs.Compose`, so that its ``inv``
    runs after the executor's and sees ``"action"`` and ``"executed_index"``.

    Args:
        head: the trained head.
        obs_norm, action_norm: the base policy's normalizers.

    Keyword Args:
        observation_key, action_key, index_key: where it reads (and writes the action).

    Examples:
        >>> import torch
        >>> from torchrl.envs import Compose, TransformedEnv
        >>> from rapac_rl.envs import make_env
        >>> from rapac_rl.policies.normalizer import Normalizer
        >>> from rapac_rl.transforms import DelayedActionChunk
        >>> head = A2C2Head(A2C2Config(obs_dim=3, action_dim=1))
        >>> fix = A2C2Correction(head, Normalizer(3), Normalizer(1))
        >>> env = TransformedEnv(make_env("gym/Pendulum-v1"), Compose(fix, DelayedActionChunk(8, 4, delay=2)))
        >>> rollout = env.rollout(5, lambda td: td.set("action_chunk", torch.zeros(*td.shape, 8, 1)))
        >>> rollout["next", "executed_action"].shape
        torch.Size([5, 1])
    """

    def __init__(
        self,
        head: A2C2Head,
        obs_norm: Normalizer,
        action_norm: Normalizer,
        *,
        observation_key: NestedKey = "observation",
        action_key: NestedKey = "action",
        index_key: NestedKey = "executed_index",
    ):
        super().__init__(in_keys=[], out_keys=[])
        self.head, self.obs_norm, self.action_norm = head, obs_norm, action_norm
        self.observation_key, self.action_key, self.index_key = observation_key, action_key, index_key

    @torch.no_grad()
    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get(self.action_key)
        obs = self.obs_norm.normalize(tensordict.get(self.observation_key))
        residual = self.head(obs, self.action_norm.normalize(action), tensordict.get(self.index_key))
        return tensordict.set(self.action_key, action + residual * self.action_norm.scale)


class A2C2Actor(GeneratorActor):
    """The frozen base actor (either family) together with its trained correction head.

    The actor writes the base's chunks; :meth:`correction` builds the transform to compose
    with the executor (a fresh one per env, sharing the head). The head sees the latest
    observation alone, whatever history the base conditions on. Alignment ``"request"``.
    """

    alignment = "request"

    def __init__(self, policy: ChunkGenerator, head: A2C2Head, **kwargs):
        super().__init__(policy, **kwargs)
        self.head = head

    def correction(self, **keys) -> A2C2Correction:
        """A transform that applies this actor's head, for ``Compose(correction, DelayedActionChunk(...))``."""
        return A2C2Correction(self.head, self.policy.obs_norm, self.policy.action_norm, **keys)

    def loss(self, batch: TensorDictBase) -> torch.Tensor:
        """MSE of the head's residual on a batch of :func:`a2c2_samples`."""
        residual = self.head(batch.get("observation"), batch.get("base_action"), batch.get("index"))
        return nn.functional.mse_loss(residual, batch.get("target"))


@torch.no_grad()
def a2c2_samples(
    demos: TensorDictBase,
    policy: ChunkGenerator,
    generator: torch.Generator | None = None,
    batch_size: int = 1024,
    noise_scale: float = 1.0,
) -> TensorDict:
    """Per-step training samples for the head, with base chunks sampled on demo observations.

    For every demo step ``t`` the frozen base samples a chunk from ``o_t`` (from
    ``o_{t-To+1} .. o_t`` for a base with an observation history, the first observation
    repeated before an episode's start); each of its entries ``k`` whose step ``t + k``
    is in the same episode gives one sample:
    ``"observation"`` = normalized ``o_{t+k}``, ``"base_action"`` = the chunk's entry ``k``
    (normalized), ``"index"`` = ``k`` ``[1]``, ``"target"`` = normalized ``a_{t+k}`` minus it.
    ``noise_scale`` scales the base's initial noise, as the actor the head corrects at
    evaluation does (:class:`~rapac_rl.policies.GeneratorActor`).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from rapac_rl.policies import FlowMixerConfig, FlowPolicy
        >>> demos = TensorDict(observation=torch.randn(10, 3), action=torch.randn(10, 2),
        ...                    episode=torch.arange(10) // 5, batch_size=[10])
        >>> samples = a2c2_samples(demos, FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2, horizon=4)))
        >>> samples.shape  # 2 episodes of 5 steps: 5 + 4 + 3 + 2 + 2 * 1 ... per episode
        torch.Size([28])
    """
    horizon = policy.config.horizon
    padded = pad_episodes(demos, horizon - 1)
    is_pad = padded.get("is_pad")
    starts = (~is_pad).nonzero().squeeze(-1)
    obs = policy.obs_norm.normalize(padded.get("observation"))
    condition = obs if policy.obs_horizon == 1 else obs[history_index(padded.get("episode"), policy.obs_horizon)]
    actions = policy.action_norm.normalize(padded.get("action"))
    chunks = []
    for part in starts.split(batch_size):
        noise = noise_scale * torch.randn((part.numel(), horizon, policy.config.action_dim), generator=generator)
        chunks.append(policy.sample(condition[part], noise, generator=generator))
    chunk = torch.cat(chunks)
    steps = starts.unsqueeze(-1) + torch.arange(horizon)
    valid = ~is_pad[steps]
    index = torch.arange(horizon).expand_as(steps)
    return TensorDict(
        observation=obs[steps][valid],
        base_action=chunk[valid],
        index=index[valid].unsqueeze(-1),
        target=actions[steps][valid] - chunk[valid],
        batch_size=[int(valid.sum())],
    )
