"""The flow base policy: normalizer, mixer, flow-matching loss, Euler sampling and its actor."""

import pytest
import torch
from tensordict import TensorDict

from rapac_rl.data.samples import sample_buffer
from rapac_rl.data.demos import load_demos
from rapac_rl.policies import ChunkActor, FlowActor, FlowMixerConfig, FlowPolicy, Normalizer
from fitting import fit
from synthetic_demos import ACTION_DIM, OBS_DIM, write_synthetic_demos


def tiny_policy(horizon: int = 8) -> FlowPolicy:
    config = FlowMixerConfig(obs_dim=OBS_DIM, action_dim=ACTION_DIM, horizon=horizon, channels=32, blocks=1,
                             token_hidden=8, channel_hidden=32)
    return FlowPolicy(config)


def test_normalizer_modes_round_trip():
    data = torch.randn(200, 3) * torch.tensor([1.0, 5.0, 0.0]) + 2
    minmax = Normalizer(3, "minmax").fit(data)
    normalized = minmax.normalize(data)
    assert torch.allclose(normalized[:, :2].min(0).values, torch.tensor([-1.0, -1.0]), atol=1e-5)
    assert torch.allclose(normalized[:, :2].max(0).values, torch.tensor([1.0, 1.0]), atol=1e-5)
    assert torch.all(normalized[:, 2] == 0)  # a constant feature
    meanstd = Normalizer(3, "meanstd").fit(data)
    assert torch.allclose(meanstd.normalize(data)[:, :2].std(0, correction=0), torch.ones(2), atol=1e-4)
    assert torch.allclose(meanstd.denormalize(meanstd.normalize(data)), data, atol=1e-5)
    assert set(meanstd.state_dict()) == {"loc", "scale"}


def test_parameter_counts_of_named_sizes():
    paper = FlowPolicy(FlowMixerConfig.named("paper", obs_dim=108, action_dim=6))
    cpu = FlowPolicy(FlowMixerConfig.named("cpu", obs_dim=108, action_dim=6))
    assert 2.8e6 < sum(p.numel() for p in paper.net.parameters()) < 3.2e6
    assert sum(p.numel() for p in cpu.net.parameters()) < 0.2e6


def test_flow_loss_decreases_on_toy_demos(tmp_path):
    torch.manual_seed(0)
    demos, _ = load_demos(write_synthetic_demos(tmp_path, episodes=8))
    policy = tiny_policy().fit_normalizers(demos["observation"], demos["action"])
    g = torch.Generator().manual_seed(0)
    rb = sample_buffer(demos, 8, 0, 64, policy.obs_norm, policy.action_norm, g)

    def loss():
        batch = rb.sample()
        return policy.loss(batch["observation"], batch["target", "actions"], generator=g)

    losses = fit(policy.parameters(), loss, 120, 3e-3)
    assert sum(losses[-20:]) / 20 < 0.5 * sum(losses[:20]) / 20


def test_sampling_is_five_euler_steps_from_the_given_noise():
    policy = tiny_policy()
    for p in policy.net.out_proj.parameters():
        torch.nn.init.normal_(p)
    obs, noise = torch.randn(3, OBS_DIM), torch.randn(3, 8, ACTION_DIM)
    x = noise
    for i in range(5):
        x = x + 0.2 * policy.net(x, torch.full((3,), i / 5), obs)
    assert policy.steps == 5
    assert torch.equal(policy.sample(obs, noise), x)


def test_actor_writes_denormalized_chunks_and_noise_is_controllable():
    policy = tiny_policy()
    policy.action_norm.loc.fill_(3.0)
    td = TensorDict(observation=torch.randn(4, OBS_DIM), noise=torch.zeros(4, 8, ACTION_DIM), batch_size=[4])
    chunk = FlowActor(policy, noise_key="noise")(td)["action_chunk"]
    assert torch.equal(chunk, torch.full((4, 8, ACTION_DIM), 3.0))  # fresh net: zero velocity
    a = FlowActor(policy, generator=torch.Generator().manual_seed(1))(td.clone())["action_chunk"]
    b = FlowActor(policy, generator=torch.Generator().manual_seed(1))(td.clone())["action_chunk"]
    assert torch.equal(a, b)
    request = torch.tensor([[True], [False], [True], [False]])
    out = ChunkActor(FlowActor(policy, noise_key="noise"))(td.clone().set("request", request))
    assert out["action_chunk"].shape == (4, 8, ACTION_DIM) and torch.all(out["action_chunk"][1] == 0)


def test_noise_scale_samples_from_scaled_noise_and_zero_is_deterministic():
    policy = tiny_policy()
    for p in policy.net.out_proj.parameters():
        torch.nn.init.normal_(p)
    obs = TensorDict(observation=torch.randn(4, OBS_DIM), batch_size=[4])
    drawn = torch.randn((4, 8, ACTION_DIM), generator=torch.Generator().manual_seed(3))
    given = FlowActor(policy, noise_key="noise")(obs.clone().set("noise", 0.5 * drawn))["action_chunk"]
    half = FlowActor(policy, generator=torch.Generator().manual_seed(3), noise_scale=0.5)(obs.clone())["action_chunk"]
    assert torch.allclose(half, given)
    zero = [FlowActor(policy, generator=torch.Generator().manual_seed(s), noise_scale=0.0)(obs.clone())["action_chunk"]
            for s in (1, 2)]
    assert torch.equal(zero[0], zero[1]) and not torch.allclose(zero[0], half)
    for bad in (-0.5, float("nan")):
        with pytest.raises(ValueError, match=f"noise_scale must be a finite number >= 0, got {bad}"):
            FlowActor(policy, noise_scale=bad)

