"""A tiny batched env for executor tests: it echoes the action it received and ends
episodes at seeded random lengths, so auto-resets land in the middle of chunks."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase


class CountingEnv(EnvBase):
    """Observation: [episode step, env index, episodes finished] and the last received action."""

    def __init__(self, num_envs: int = 3, action_dim: int = 2, min_len: int = 3, max_len: int = 20):
        super().__init__(batch_size=torch.Size([num_envs]))
        self.action_dim, self.min_len, self.max_len = action_dim, min_len, max_len
        self.rng = torch.Generator().manual_seed(0)
        n = (num_envs,)
        self.observation_spec = Composite(
            observation=Unbounded((*n, 3), dtype=torch.float64),
            received=Unbounded((*n, action_dim), dtype=torch.float64),
            shape=n,
        )
        self.action_spec = Unbounded((*n, action_dim), dtype=torch.float64)
        self.reward_spec = Unbounded((*n, 1))
        self.done_spec = Composite(
            done=Categorical(2, (*n, 1), dtype=torch.bool),
            terminated=Categorical(2, (*n, 1), dtype=torch.bool),
            truncated=Categorical(2, (*n, 1), dtype=torch.bool),
            shape=n,
        )
        self.step_in_episode = torch.zeros(num_envs, dtype=torch.float64)
        self.episodes = torch.zeros(num_envs, dtype=torch.float64)
        self.length = torch.zeros(num_envs, dtype=torch.float64)
        self.last = torch.zeros(num_envs, action_dim, dtype=torch.float64)

    def _set_seed(self, seed: int | None) -> None:
        self.rng.manual_seed(int(seed))

    def _obs(self) -> TensorDict:
        index = torch.arange(self.batch_size[0], dtype=torch.float64)
        obs = torch.stack([self.step_in_episode, index, self.episodes], -1)
        return TensorDict({"observation": obs, "received": self.last.clone()}, self.batch_size)

    def _reset(self, tensordict: TensorDictBase | None) -> TensorDictBase:
        reset = torch.ones(self.batch_size, dtype=torch.bool)
        if tensordict is not None and "_reset" in tensordict.keys():
            reset = tensordict["_reset"].reshape(self.batch_size)
        lengths = torch.randint(self.min_len, self.max_len + 1, self.batch_size, generator=self.rng)
        self.length = torch.where(reset, lengths.double(), self.length)
        self.episodes = torch.where(reset & (self.step_in_episode > 0), self.episodes + 1, self.episodes)
        self.step_in_episode = torch.where(reset, 0.0, self.step_in_episode)
        self.last = torch.where(reset.unsqueeze(-1), 0.0, self.last)
        out = self._obs()
        false = torch.zeros(*self.batch_size, 1, dtype=torch.bool)
        out.update({"done": false, "terminated": false.clone(), "truncated": false.clone()})
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self.last = tensordict["action"].clone()
        self.step_in_episode = self.step_in_episode + 1
        out = self._obs()
        done = (self.step_in_episode >= self.length).unsqueeze(-1)
        out.update(
            {
                "reward": self.last.sum(-1, keepdim=True).float(),
                "done": done,
                "terminated": done.clone(),
                "truncated": torch.zeros_like(done),
            }
        )
        return out


def chunk_policy(td: TensorDictBase, horizon: int) -> TensorDictBase:
    """A deterministic chunk that encodes where and when it was planned, and its pending input."""
    obs = td["observation"]
    steps = torch.arange(horizon, dtype=torch.float64)
    base = obs[..., 0:1] * 100 + obs[..., 1:2] * 1e5 + obs[..., 2:3] * 1e3
    chunk = base.unsqueeze(-1) + steps.view(horizon, 1) + torch.tensor([0.0, 0.5])
    if ("pending", "mask") in td.keys(True):
        chunk = chunk + 1e-3 * td["pending", "mask"].sum(-1)[..., None, None]
    return td.set("action_chunk", chunk)


class CountingChunkPolicy(TensorDictModuleBase):
    """:func:`chunk_policy` as a (picklable) tensordict module."""

    def __init__(self, horizon: int):
        super().__init__()
        self.horizon = horizon
        self.in_keys = ["observation", ("pending", "mask")]  # the mask where the executor provides one
        self.out_keys = ["action_chunk"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return chunk_policy(tensordict, self.horizon)
