"""EpisodeBudget: copies past their episodes are not stepped, and the kept episodes do not change."""

import functools

from torchrl.collectors import Collector
from torchrl.envs import SerialEnv, TransformedEnv

from counting_env import CountingChunkPolicy, CountingEnv
from rapac_rl.rollouts import EpisodeReducer, collect_episodes
from rapac_rl.transforms import DelayedActionChunk, EpisodeBudget


class CountedEnv(CountingEnv):
    """One copy of :class:`CountingEnv` with episodes of ``length`` steps, counting the steps it takes."""

    steps = 0

    def __init__(self, length: int):
        super().__init__(num_envs=1, min_len=length, max_len=length)

    def _step(self, tensordict):
        CountedEnv.steps += 1
        return super()._step(tensordict)


def copies(lengths) -> SerialEnv:
    return SerialEnv(len(lengths), [functools.partial(CountedEnv, n) for n in lengths])


def delayed(lengths):
    return TransformedEnv(copies(lengths), DelayedActionChunk(8, 4, delay=2))


def test_copies_past_their_budget_are_not_stepped():
    env = TransformedEnv(copies((5, 20)), EpisodeBudget(2))
    CountedEnv.steps = 0
    rollout = env.rollout(40, break_when_any_done=False)
    # the short copy runs 2 x 5 steps, the long one 2 x 20: 50 sim steps instead of 80
    assert CountedEnv.steps == 50
    assert rollout["next", "done"][0].sum() == 2 and rollout["next", "done"][1].sum() == 2
    assert env.transform.finished.flatten().tolist() == [2, 2]
    # a skipped copy repeats its last observation
    assert (rollout["next", "observation"][0, 10:] == rollout["observation"][0, 10:]).all()


def test_collected_episodes_are_those_of_the_unbudgeted_run():
    lengths = (6, 13, 21)
    CountedEnv.steps = 0
    budgeted = collect_episodes(functools.partial(delayed, lengths), CountingChunkPolicy(8), 6,
                                steps_per_batch=16, seed=3, progress=False)
    assert CountedEnv.steps == 2 * sum(lengths)  # each copy runs exactly its two episodes
    collector = Collector(functools.partial(delayed, lengths), CountingChunkPolicy(8), frames_per_batch=48,
                          total_frames=-1, auto_register_policy_transforms=False)
    collector.set_seed(3)
    reducer = EpisodeReducer(per_slot=2)
    for batch in collector:
        reducer.add(batch)
        if reducer.full(3):
            break
    collector.shutdown()
    unbudgeted = sorted(reducer.records, key=lambda r: (r.index, r.slot))
    assert [r.as_dict() for r in budgeted] == [r.as_dict() for r in unbudgeted]
    assert [r.length for r in budgeted] == [6, 13, 21] * 2
