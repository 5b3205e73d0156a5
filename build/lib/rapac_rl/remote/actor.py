"""A torchrl actor whose chunks come from a policy server."""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from rapac_rl.remote.client import PolicyClient
from rapac_rl.remote.protocol import InferRequest

PENDING_KEYS = (("pending", "actions"), ("pending", "mask"), ("pending", "delay"))
QUEUE_KEYS = (("queue", "actions"), ("queue", "mask"))


def request_keys(metadata: dict) -> list:
    """The tensordict entries a request to this server carries."""
    return [metadata["observation_key"], *PENDING_KEYS, *(QUEUE_KEYS if metadata["reads_queue"] else ())]


def build_request(tensordict: TensorDictBase, metadata: dict) -> InferRequest:
    """An infer request from the executor's entries of ``tensordict`` (its batch dims flattened)."""
    tensordict = tensordict.reshape(-1)

    def array(key) -> np.ndarray:
        return tensordict.get(key).detach().cpu().numpy()

    queue = [array(k) for k in QUEUE_KEYS] if metadata["reads_queue"] else [None, None]
    return InferRequest(0, array(metadata["observation_key"]), *(array(k) for k in PENDING_KEYS), *queue)


class RemoteActor(TensorDictModuleBase):
    """Writes ``"action_chunk"`` from the server's reply to the observation and pending entries.

    A drop-in actor for :class:`~rapac_rl.transforms.DelayedActionChunk` rollouts (wrap it in
    :class:`~rapac_rl.policies.ChunkActor` to call the server at request steps only): each
    call blocks until the reply is there, so the delay is still the executor's simulated
    one. :class:`~rapac_rl.remote.RemoteControlLoop` runs the same server in wall-clock time.

    Args:
        client: a connected :class:`~rapac_rl.remote.PolicyClient`.

    Keyword Args:
        timeout_s: how long one call waits for its reply.

    Attributes:
        alignment: the served method's, as the executor must install its chunks.
        round_trips_s: the measured round trip of every call.

    Examples:
        >>> import torch
        >>> from rapac_rl.envs import make_env
        >>> from rapac_rl.policies import ChunkActor, FlowActor, FlowMixerConfig, FlowPolicy
        >>> from rapac_rl.remote import PolicyClient, PolicyServer, actor_metadata
        >>> from rapac_rl.transforms import DelayedActionChunk
        >>> local = FlowActor(FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=1)))
        >>> server = PolicyServer(local, actor_metadata(local), port=0).start()
        >>> client = PolicyClient(server.url)
        >>> env = make_env("gym/Pendulum-v1").append_transform(DelayedActionChunk(8, 4, delay=2))
        >>> remote = RemoteActor(client)
        >>> env.rollout(8, ChunkActor(remote))["next", "executed_action"].shape, len(remote.round_trips_s)
        (torch.Size([8, 1]), 2)
        >>> client.close(); server.stop()
    """

    def __init__(self, client: PolicyClient, *, timeout_s: float = 30.0):
        super().__init__()
        self.client, self.timeout_s = client, timeout_s
        self.metadata = client.metadata
        self.alignment = self.metadata["alignment"]
        self.in_keys = request_keys(self.metadata)
        self.out_keys = ["action_chunk"]
        self.round_trips_s: list[float] = []

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        reply = self.client.infer(build_request(tensordict, self.metadata), self.timeout_s)
        self.round_trips_s.append(reply.round_trip_s)
        chunk = torch.from_numpy(reply.action_chunk).reshape(*tensordict.shape, *reply.action_chunk.shape[1:])
        return tensordict.set("action_chunk", chunk.to(tensordict.device))
