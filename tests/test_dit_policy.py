"""The diffusion-transformer base policy: shapes, attention structure, DDPM loss, DDPM/DDIM sampling, actor."""

import subprocess
import sys

import pytest
import torch
from tensordict import TensorDict

from rapac_rl.data.samples import sample_buffer
from rapac_rl.data.task_demos import load_task_demos
from rapac_rl.policies import DiffusionActor, DiffusionPolicy, DiTConfig, NoiseSchedule, RAPACActor, RAPACConfig
from fitting import fit
from robomimic_demos import ACTION_DIM, OBS_DIM, write_tiny_hdf5


def tiny_dit(sampler: str = "ddim", steps: int = 4, horizon: int = 16) -> DiffusionPolicy:
    config = DiTConfig(obs_dim=OBS_DIM, action_dim=ACTION_DIM, horizon=horizon, n_layer=2, n_head=2, n_emb=32)
    return DiffusionPolicy(config, NoiseSchedule(sampler=sampler, inference_steps=steps))


def test_shapes_and_any_batch_shape():
    policy = tiny_dit()
    net = policy.net
    for lead in ((), (3,), (2, 3)):
        eps = net(torch.randn(*lead, 16, ACTION_DIM), torch.randint(100, lead), torch.randn(*lead, 2, OBS_DIM))
        assert eps.shape == (*lead, 16, ACTION_DIM)
    assert policy.sample(torch.randn(5, 2, OBS_DIM), torch.randn(5, 16, ACTION_DIM)).shape == (5, 16, ACTION_DIM)
    assert policy.obs_horizon == 2 and policy.family == "dit"


def test_self_attention_is_causal_and_every_token_sees_both_frames():
    torch.manual_seed(0)
    net = tiny_dit().net.eval()
    x, k, obs = torch.randn(2, 16, ACTION_DIM), torch.tensor([10, 90]), torch.randn(2, 2, OBS_DIM)
    eps = net(x, k, obs)
    later = x.clone()
    later[:, 9:] += 1.0
    changed = net(later, k, obs)
    assert torch.allclose(changed[:, :9], eps[:, :9], atol=1e-6)
    assert not torch.allclose(changed[:, 9:], eps[:, 9:])
    for frame in (0, 1):  # both observations reach the first action token
        other = obs.clone()
        other[:, frame] += 1.0
        assert not torch.allclose(net(x, k, other)[:, 0], eps[:, 0])


def test_memory_tokens_are_masked_where_invalid():
    torch.manual_seed(0)
    net = tiny_dit().net.eval()
    x, k, obs = torch.randn(2, 16, ACTION_DIM), torch.tensor([5, 50]), torch.randn(2, 2, OBS_DIM)
    memory, mask = torch.randn(2, 3, 32), torch.tensor([[True, False, False], [True, True, False]])
    eps = net(x, k, obs, memory, mask)
    other = memory.clone()
    other[~mask] = 100.0
    assert torch.equal(net(x, k, obs, other, mask), eps)
    none = net(x, k, obs, memory, torch.zeros_like(mask))
    assert torch.allclose(none, net(x, k, obs), atol=1e-6)  # all masked: the condition memory alone


def test_loss_decreases_on_a_toy_set(tmp_path):
    torch.manual_seed(0)
    demos, task = load_task_demos(write_tiny_hdf5(tmp_path / "toy.hdf5", demos=6))
    assert task == "robomimic/can"
    policy = tiny_dit().fit_normalizers(demos["observation"], demos["action"])
    g = torch.Generator().manual_seed(0)
    rb = sample_buffer(demos, 16, 0, 64, policy.obs_norm, policy.action_norm, g, obs_horizon=2)

    def loss():
        batch = rb.sample()
        assert batch["observation"].shape == (64, 2, OBS_DIM)
        return policy.loss(batch["observation"], batch["target", "actions"], generator=g)

    losses = fit(policy.parameters(), loss, 120, 3e-3, torch.optim.AdamW)
    assert sum(losses[-20:]) / 20 < 0.5 * sum(losses[:20]) / 20


def test_ddim_is_deterministic_and_ddpm_draws_its_step_noise_from_the_generator():
    obs, noise = torch.randn(3, 2, OBS_DIM), torch.randn(3, 16, ACTION_DIM)
    ddim = tiny_dit("ddim").eval()
    assert torch.equal(ddim.sample(obs, noise), ddim.sample(obs, noise))
    assert ddim.inference_scheduler.timesteps.tolist() == [75, 50, 25, 0]
    ddpm = tiny_dit("ddpm").eval()
    run = lambda seed: ddpm.sample(obs, noise, generator=torch.Generator().manual_seed(seed))  # noqa: E731
    assert torch.equal(run(1), run(1)) and not torch.equal(run(1), run(2))
    assert run(1).abs().max() <= 1.0  # clipped predictions keep chunks in the normalized range


def test_named_sizes_spec_round_trip_and_paper_counts():
    paper = DiffusionPolicy.named("paper", obs_dim=23, action_dim=7)
    cpu = DiffusionPolicy.named("cpu", obs_dim=23, action_dim=7)
    assert (paper.schedule.sampler, paper.schedule.inference_steps) == ("ddpm", 100)
    assert (cpu.schedule.sampler, cpu.schedule.inference_steps) == ("ddim", 10)
    assert sum(p.numel() for p in paper.net.parameters()) == 8_968_455
    assert sum(p.numel() for p in cpu.net.parameters()) < 1.3e6
    medium = DiffusionPolicy.named("medium", obs_dim=23, action_dim=7)
    assert (medium.schedule.sampler, medium.schedule.inference_steps) == ("ddim", 10)
    assert sum(p.numel() for p in medium.net.parameters()) == 3_868_231
    report = RAPACActor(paper, RAPACConfig(max_delay=7)).parameter_report()
    assert report["lora"] == 807_504  # the paper: 805K on Can / Square
    assert report["encoder"] == (8 * 256 + 256) + (256 * 256 + 256) + 7 * 256
    rebuilt = DiffusionPolicy.from_spec(cpu.spec())
    assert rebuilt.spec() == cpu.spec() and rebuilt.config == cpu.config
    assert "obs_quaternions" not in cpu.spec()  # the specs (and hashes) of bases saved before the option


def test_quaternion_features_are_sign_free_and_round_trip():
    from rapac_rl.policies.normalizer import Normalizer

    torch.manual_seed(0)
    obs = torch.randn(50, 2, 9)
    obs[..., 2:6] = torch.nn.functional.normalize(obs[..., 2:6], dim=-1)
    policy = DiffusionPolicy(DiTConfig(obs_dim=9, action_dim=2, horizon=4, n_layer=1, n_emb=32), obs_quaternions=(2,))
    policy.fit_normalizers(obs, torch.rand(50, 2))
    assert policy.config.obs_dim == 11 and policy.net.cond_obs_emb.in_features == 11
    flipped = obs.clone()
    flipped[..., 2:6] *= -1
    assert torch.allclose(policy.obs_norm.normalize(obs), policy.obs_norm.normalize(flipped), atol=1e-6)
    assert torch.equal(policy.obs_norm.normalize(obs)[..., :2], Normalizer(2).fit(obs[..., :2]).normalize(obs[..., :2]))
    rebuilt = DiffusionPolicy.from_spec(policy.spec())
    rebuilt.load_state_dict(policy.state_dict())
    assert rebuilt.spec()["obs_quaternions"] == [2] and rebuilt.spec()["net"]["obs_dim"] == 9
    noise = torch.randn(3, 4, 2)
    x = policy.obs_norm.normalize(obs[:3])
    assert torch.equal(policy.eval().sample(x, noise), rebuilt.eval().sample(rebuilt.obs_norm.normalize(obs[:3]), noise))
    with pytest.raises(ValueError, match=r"quaternions=\(7,\)"):
        Normalizer(9, quaternions=(7,))
    with pytest.raises(ValueError, match="no inverse"):
        policy.obs_norm.denormalize(x)


def test_actor_reads_the_history_and_writes_denormalized_chunks():
    policy = tiny_dit().eval()
    policy.action_norm.loc.fill_(3.0)
    policy.action_norm.scale.fill_(0.5)
    td = TensorDict(observation_history=torch.randn(4, 2, OBS_DIM), noise=torch.randn(4, 16, ACTION_DIM),
                    batch_size=[4])
    actor = DiffusionActor(policy, noise_key="noise")
    assert actor.in_keys == ["observation_history", "noise"]
    chunk = actor(td)["action_chunk"]
    expected = policy.sample(policy.obs_norm.normalize(td["observation_history"]), td["noise"]) * 0.5 + 3.0
    assert torch.equal(chunk, expected)


def test_diffusers_is_imported_lazily():
    code = ("import sys, rapac_rl.policies, rapac_rl.baselines, rapac_rl.cli.train as t, rapac_rl.cli.eval as e; "
            "t.build_parser(); e.build_parser(); print('diffusers' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
