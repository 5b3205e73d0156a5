"""Two-frame observation histories: in training samples and on the env side, padded alike at episode starts."""

import torch
from torchrl.collectors import Collector
from torchrl.envs import Compose, TransformedEnv

from counting_env import CountingEnv
from rapac_rl.data.samples import history_index, sample_buffer
from rapac_rl.policies import Normalizer
from rapac_rl.transforms import DelayedActionChunk, ObservationHistory
from test_samples import numbered_demos


def test_history_index_repeats_the_first_step_of_each_episode():
    index = history_index(torch.tensor([0, 0, 0, 1, 1, 2]), 3)
    assert index.tolist() == [[0, 0, 0], [0, 0, 1], [0, 1, 2], [3, 3, 3], [3, 3, 4], [5, 5, 5]]


def test_buffer_samples_carry_the_previous_observation():
    demos = numbered_demos()  # observation = action = 100 * episode + step
    identity = Normalizer(1)
    rb = sample_buffer(demos, 3, 2, 64, identity, identity, torch.Generator().manual_seed(0), obs_horizon=2)
    seen = set()
    for row in rb.sample().unbind(0):
        previous, current = row["observation"][:, 0].tolist()
        episode, t = divmod(int(current), 100)
        assert previous == 100 * episode + max(t - 1, 0)
        d = int(row["pending", "delay"])
        assert row["target", "actions"][0, 0] == 100 * episode + min(t + d, {0: 4, 1: 2}[episode])
        seen.add((episode, t))
    assert (0, 0) in seen and (1, 0) in seen


def test_env_history_matches_training_padding_through_partial_resets():
    def make():
        return TransformedEnv(CountingEnv(3), Compose(ObservationHistory(2), DelayedActionChunk(8, 4, 2)))

    def policy(td):
        return td.set("action_chunk", torch.zeros(*td.shape, 8, 2, dtype=torch.float64))

    batch = next(iter(Collector(make, policy, frames_per_batch=90, total_frames=90)))
    history, obs = batch["observation_history"], batch["observation"]
    assert history.shape == (3, 30, 2, 3)
    starts = obs[..., 0] == 0  # CountingEnv's step counter: 0 right after a reset
    assert starts[:, 1:].any()  # some copies were reset mid-batch
    previous = torch.cat([obs[:, :1], obs[:, :-1]], 1)
    assert torch.equal(history[..., 1, :], obs)
    assert torch.equal(history[..., 0, :], torch.where(starts.unsqueeze(-1), obs, previous))
