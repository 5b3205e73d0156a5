"""The executor in ParallelEnv, under Collector and MultiSyncCollector, and on native auto-reset."""

from __future__ import annotations

import functools

import pytest
import torch
from torchrl.envs import GymEnv, ParallelEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from counting_env import CountingEnv
from rapac_rl.rollouts import EpisodeReducer, collect_episodes
from rapac_rl.transforms import DelayedActionChunk, UniformDelay
from test_delayed_action_chunk import check_against_reference, make_actor


def delayed_counting_env(num_envs=2, alignment="response"):
    return TransformedEnv(
        CountingEnv(num_envs, max_len=15), DelayedActionChunk(8, 4, UniformDelay(0, 4), alignment=alignment)
    )


def test_parallel_env_matches_reference_and_is_seeded():
    env = ParallelEnv(2, functools.partial(delayed_counting_env, 1))
    try:
        check_env_specs(env, seed=0)
        env.set_seed(1)
        data = env.rollout(60, make_actor(8), break_when_any_done=False).squeeze(1)
        assert data["next", "done"].any()
        check_against_reference(data, 8, 4, 4, "response")
        env.set_seed(1)
        again = env.rollout(60, make_actor(8), break_when_any_done=False).squeeze(1)
        torch.testing.assert_close(data["pending", "delay"], again["pending", "delay"])
        assert not torch.equal(data["pending", "delay"][0], data["pending", "delay"][1]), "workers share a stream"
    finally:
        env.close()


@pytest.mark.parametrize("workers", [1, 2])
def test_collectors_give_episode_records(workers):
    records = collect_episodes(
        functools.partial(delayed_counting_env, 2), make_actor(8), episodes=8,
        num_workers=workers, steps_per_batch=16, seed=0, progress=False,
    )
    assert len(records) == 8
    assert {(r.index, r.slot) for r in records} == {(i, s) for i in range(8 // (2 * workers)) for s in range(2 * workers)}
    for r in records:
        assert 3 <= r.length <= 15
        assert r.success is None
        assert r.delays[0] == 0 and len(r.delays) == (r.length + 3) // 4
        assert all(0 <= d <= 4 for d in r.delays)


def test_reducer_carries_episodes_across_batches():
    env = delayed_counting_env(2)
    env.set_seed(0)
    data = env.rollout(50, make_actor(8), break_when_any_done=False)
    whole = EpisodeReducer(per_slot=100)
    whole.add(data)
    pieces = EpisodeReducer(per_slot=100)
    for part in data.split(7, dim=1):
        pieces.add(part)
    def by_slot(reducer):
        return sorted((r.as_dict() for r in reducer.records), key=lambda r: (r["slot"], r["index"]))

    assert by_slot(whole) == by_slot(pieces)
    lengths = [r.length for r in whole.records if r.slot == 0]
    done_steps = data["next", "done"][0].squeeze(-1).nonzero().flatten()
    assert lengths == torch.diff(done_steps, prepend=torch.tensor([-1])).tolist()
    returns = [r.episode_return for r in whole.records if r.slot == 0]
    first = data["next", "reward"][0, : lengths[0]].sum().item()
    assert returns[0] == pytest.approx(first)


def test_native_autoreset_gym_vector_env_restarts_the_executor():
    env = TransformedEnv(GymEnv("Pendulum-v1", num_envs=2), DelayedActionChunk(4, 3, 1))
    env.set_seed(0)

    def policy(td):
        return td.set("action_chunk", torch.ones(*td.shape, 4, 1))

    data = env.rollout(210, policy, break_when_any_done=False)
    step = data["executor", "step"].squeeze(-1)
    done = data["next", "done"].squeeze(-1)
    assert done.any(), "Pendulum's time limit must end the episodes"
    for i, t in done.nonzero().tolist():
        if t + 1 < step.shape[1]:
            assert step[i, t + 1] == 0 and data["request"][i, t + 1]


def test_unpicklable_env_fn_with_workers_fails_clearly():
    with pytest.raises(ValueError, match="create_env_fn=.*cannot be pickled"):
        collect_episodes(lambda: delayed_counting_env(2), make_actor(8), episodes=2, num_workers=2, progress=False)
