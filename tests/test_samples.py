"""Delay-conditioned training samples (paper, Method A) through torchrl's replay buffer."""

import torch
from tensordict import TensorDict

from rapac_rl.data.samples import delay_conditioned, pad_episodes, sample_buffer
from rapac_rl.policies import Normalizer


def numbered_demos() -> TensorDict:
    """Two episodes (5 and 3 steps); action = observation = 100 * episode + step."""
    episode = torch.tensor([0, 0, 0, 0, 0, 1, 1, 1])
    step = torch.tensor([0, 1, 2, 3, 4, 0, 1, 2])
    value = (100 * episode + step).float().unsqueeze(-1)
    return TensorDict(observation=value, action=value.clone(), episode=episode, batch_size=[8])


def test_hand_computed_case_with_episode_end_padding():
    padded = pad_episodes(numbered_demos(), pad=4)  # windows of d_max + H = 2 + 3 = 5
    assert padded["action"].squeeze(-1).tolist() == [0, 1, 2, 3, 4, 4, 4, 4, 4, 100, 101, 102, 102, 102, 102, 102]
    # the window starting at t = 3 of episode 0, with d = 2, H = 3, d_max = 2
    window = padded[3:8]
    out = delay_conditioned(window["action"].unsqueeze(0), window["is_pad"].unsqueeze(0), torch.tensor([2]), 3, 2)
    assert out["target"].squeeze(-1).tolist() == [[4.0, 4.0, 4.0]]  # a_5 .. a_7: past the end, a_4 repeats
    assert out["target_is_pad"].tolist() == [[True, True, True]]
    assert out["pending"].squeeze(-1).tolist() == [[3.0, 4.0]]  # a_3, a_4
    assert out["mask"].tolist() == [[True, True]]
    # t = 1, d = 1: target a_2 .. a_4, pending a_1 then an empty slot
    window = padded[1:6]
    out = delay_conditioned(window["action"].unsqueeze(0), window["is_pad"].unsqueeze(0), torch.tensor([1]), 3, 2)
    assert out["target"].squeeze(-1).tolist() == [[2.0, 3.0, 4.0]]
    assert out["target_is_pad"].tolist() == [[False, False, False]]
    assert out["pending"].squeeze(-1).tolist() == [[1.0, 0.0]] and out["mask"].tolist() == [[True, False]]


def test_buffer_samples_match_the_demos_for_every_start_and_delay():
    demos = numbered_demos()
    identity = Normalizer(1)  # loc 0, scale 1
    rb = sample_buffer(demos, 3, 2, 64, identity, identity, torch.Generator().manual_seed(0))
    last = {0: 4, 1: 2}
    seen = set()
    for _ in range(5):
        batch = rb.sample()
        assert batch.shape == (64,)
        for row in batch.unbind(0):
            value = int(row["observation"].item())
            episode, t = divmod(value, 100)
            d = int(row["pending", "delay"])
            seen.add((episode, t, d))
            steps = [t + d + j for j in range(3)]
            expected = [100 * episode + min(s, last[episode]) for s in steps]
            assert row["target", "actions"].squeeze(-1).tolist() == expected
            assert row["target", "is_pad"].tolist() == [s > last[episode] for s in steps]
            pending = [100 * episode + min(t + j, last[episode]) if j < d else 0 for j in range(2)]
            assert row["pending", "actions"].squeeze(-1).tolist() == pending
            assert row["pending", "mask"].tolist() == [j < d for j in range(2)]
    starts = {(e, t) for e, t, _ in seen}
    assert starts == {(0, t) for t in range(5)} | {(1, t) for t in range(3)}  # every real step, ends included
    assert {d for *_, d in seen} == {0, 1, 2}


def test_delay_free_samples_and_normalization():
    demos = numbered_demos()
    norm = Normalizer(1).fit(demos["action"])
    batch = sample_buffer(demos, 3, 0, 16, norm, norm).sample()
    assert batch["pending", "actions"].shape == (16, 0, 1) and torch.all(batch["pending", "delay"] == 0)
    assert batch["target", "actions"].min() >= -1 and batch["target", "actions"].max() <= 1


def test_a_smallest_delay_narrows_the_delays_drawn_and_keeps_the_samples_right():
    identity = Normalizer(1)
    batch = sample_buffer(numbered_demos(), 3, 2, 256, identity, identity, torch.Generator().manual_seed(0),
                          min_delay=2).sample()
    delay = batch["pending", "delay"].squeeze(-1)
    assert set(delay.tolist()) == {2}
    t = batch["observation"].squeeze(-1).long() % 100
    assert torch.equal(batch["pending", "actions"][:, 0, 0] % 100, t.float())  # a_t is the first pending action
    both = sample_buffer(numbered_demos(), 3, 2, 256, identity, identity, torch.Generator().manual_seed(0),
                         min_delay=1).sample()
    assert set(both["pending", "delay"].squeeze(-1).tolist()) == {1, 2}
    try:
        sample_buffer(numbered_demos(), 3, 2, 4, identity, identity, min_delay=3)
    except ValueError as error:
        assert str(error) == "min_delay=3 must be in 0..max_delay=2"
    else:
        raise AssertionError("a min_delay above max_delay was accepted")
