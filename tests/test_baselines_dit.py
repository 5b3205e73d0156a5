"""RTC and A2C2 on the diffusion-transformer base."""

import math

import torch
from tensordict import TensorDict

from rapac_rl.baselines import A2C2Actor, A2C2Config, A2C2Head, RTCActor, RTCConfig, a2c2_samples
from rapac_rl.baselines.rtc import diffusion_guidance_scale
from rapac_rl.policies import DiffusionActor
from robomimic_demos import ACTION_DIM, OBS_DIM
from test_dit_policy import tiny_dit


def policy_with_field(sampler="ddim", steps=10):
    torch.manual_seed(0)
    policy = tiny_dit(sampler, steps)
    for p in policy.net.parameters():  # a base far from the queue's actions
        if p.dim() > 1:
            torch.nn.init.normal_(p, std=0.3)
    return policy.eval()


def queue_td(n=16, d=3, value=0.5, mask=True):
    return TensorDict(
        observation_history=torch.randn(n, 2, OBS_DIM), noise=torch.randn(n, 16, ACTION_DIM),
        pending={"delay": torch.full((n, 1), d)},
        queue={"actions": torch.full((n, 16, ACTION_DIM), value), "mask": torch.full((n, 16), mask)},
        batch_size=[n])


def test_guidance_scale_is_clipped_at_beta():
    assert diffusion_guidance_scale(0.0, 5.0) == 1.0
    assert math.isclose(diffusion_guidance_scale(0.75, 5.0), 2.0)
    assert diffusion_guidance_scale(0.999, 5.0) == 5.0


def test_hard_mask_prefix_is_honoured_more_closely_than_without_guidance():
    for sampler in ("ddim", "ddpm"):
        policy, d = policy_with_field(sampler), 3
        td = queue_td(d=d)
        target = td["queue", "actions"]
        g = lambda: torch.Generator().manual_seed(0)  # noqa: E731
        base = DiffusionActor(policy, noise_key="noise", generator=g())(td.clone())["action_chunk"]
        rtc = RTCActor(policy, RTCConfig(mask="hard", execute=8), noise_key="noise", generator=g())
        guided = rtc(td.clone())["action_chunk"]
        base_error = (base - target)[:, :d].abs().mean()
        guided_error = (guided - target)[:, :d].abs().mean()
        assert guided_error < 0.5 * base_error, (sampler, guided_error, base_error)
        assert rtc.in_keys[0] == "observation_history"


def test_beta_zero_and_an_empty_queue_give_the_base():
    policy = policy_with_field()
    td = queue_td()
    expected = DiffusionActor(policy, noise_key="noise")(td.clone())["action_chunk"]
    assert torch.equal(RTCActor(policy, RTCConfig(beta=0.0), noise_key="noise")(td.clone())["action_chunk"], expected)
    empty = queue_td(mask=False)
    empty.update(td.select("observation_history", "noise"))
    assert torch.equal(RTCActor(policy, RTCConfig(), noise_key="noise")(empty)["action_chunk"], expected)


def test_a2c2_samples_condition_the_base_on_the_history_and_the_head_on_the_latest_frame():
    demos = TensorDict(observation=torch.randn(11, OBS_DIM), action=torch.rand(11, ACTION_DIM),
                       episode=torch.tensor([0] * 6 + [1] * 5), batch_size=[11])
    policy = tiny_dit(horizon=4).fit_normalizers(demos["observation"], demos["action"])
    seen = []
    policy.net.register_forward_hook(lambda module, inputs, output: seen.append(inputs[2].clone()))
    samples = a2c2_samples(demos, policy, torch.Generator().manual_seed(0))
    per_episode = lambda n: sum(min(4, n - t) for t in range(n))  # noqa: E731
    assert samples.shape[0] == per_episode(6) + per_episode(5)
    assert samples["observation"].shape[-1] == OBS_DIM
    history = seen[0]  # [starts, 2, O]: o_{t-1}, o_t with the first frame repeated at an episode's start
    obs = policy.obs_norm.normalize(demos["observation"])
    assert torch.equal(history[:, 1], obs) and torch.equal(history[0, 0], obs[0]) and torch.equal(history[6, 0], obs[6])
    assert torch.equal(history[1:6, 0], obs[:5])
    actor = A2C2Actor(policy, A2C2Head(A2C2Config(obs_dim=OBS_DIM, action_dim=ACTION_DIM, horizon=4)))
    assert actor.in_keys == ["observation_history"] and actor.correction().observation_key == "observation"
