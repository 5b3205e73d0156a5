"""ChunkActor runs its module only on requesting rows; delay models sample what they claim."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from rapac_rl.policies import ChunkActor
from rapac_rl.transforms import FixedDelay, TraceDelay, UniformDelay


def counting_module(calls):
    def plan(obs):
        calls.append(obs.shape[0])
        return obs.unsqueeze(-2).expand(-1, 4, -1).clone()

    return TensorDictModule(plan, in_keys=["observation"], out_keys=["action_chunk"])


def td(request):
    request = torch.tensor(request).unsqueeze(-1)
    return TensorDict({"observation": torch.arange(len(request)).float().unsqueeze(-1), "request": request}, [len(request)])


def test_chunk_actor_calls_only_requesting_rows():
    calls = []
    actor = ChunkActor(counting_module(calls))
    out = actor(td([True, True, True]))
    assert calls == [3]
    out = actor(td([False, True, False]))
    assert calls == [3, 1]
    assert out["action_chunk"][:, 0, 0].tolist() == [0.0, 1.0, 0.0]
    actor(td([False, False, False]))
    assert calls == [3, 1], "no request, no call"


def test_whole_batch_runs_every_row_when_any_requests_and_none_when_none_do():
    calls = []
    actor = ChunkActor(counting_module(calls), whole_batch=True)
    out = actor(td([False, True, False]))
    assert calls == [3]
    assert out["action_chunk"][:, 0, 0].tolist() == [0.0, 1.0, 2.0]  # the module's chunks on every row
    out = actor(td([False, False, False]))
    assert calls == [3] and not out["action_chunk"].any()


def test_chunk_actor_hands_the_requested_rows_of_the_declared_inputs():
    seen = []

    def plan(obs, mask):
        seen.append((obs.clone(), mask.clone()))
        return obs.unsqueeze(-2).expand(-1, 4, -1).clone()

    module = TensorDictModule(plan, in_keys=["observation", ("pending", "mask")], out_keys=["action_chunk"])
    data = td([True, False, True, True])
    data.set(("pending", "mask"), torch.tensor([[True, False], [True, True], [False, False], [True, True]]))
    data.set(("executor", "step"), torch.zeros(4, 1))  # carried by the rollout, not read by the module
    out = ChunkActor(module)(data)
    (obs, mask), = seen
    assert obs.squeeze(-1).tolist() == [0.0, 2.0, 3.0] and mask.tolist() == [[True, False], [False, False], [True, True]]
    assert out["action_chunk"][:, 0, 0].tolist() == [0.0, 0.0, 2.0, 3.0]


def test_chunk_actor_needs_a_request_before_knowing_shapes():
    with pytest.raises(RuntimeError, match="has not answered a request yet"):
        ChunkActor(counting_module([]))(td([False, False]))


def test_delay_models_sample_their_support():
    g = torch.Generator().manual_seed(0)
    assert FixedDelay(2).sample(5, g).tolist() == [2] * 5
    draws = UniformDelay(1, 3).sample(3000, g)
    assert set(draws.tolist()) == {1, 2, 3}
    assert abs((draws == 2).float().mean().item() - 1 / 3) < 0.05
    trace = TraceDelay([0.02, 0.02, 0.02, 0.07], control_period_s=0.05)
    share = (trace.sample(4000, g) == 1).float().mean().item()
    assert abs(share - 0.75) < 0.05
