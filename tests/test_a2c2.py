"""A2C2: the residual head as a transform inside the executor, and its training samples."""

import torch
from tensordict import TensorDict
from torchrl.envs import Compose, TransformedEnv

from rapac_rl.baselines import A2C2Actor, A2C2Config, A2C2Correction, A2C2Head, a2c2_samples
from rapac_rl.envs import make_env
from rapac_rl.policies import Normalizer
from rapac_rl.transforms import DelayedActionChunk
from test_flow_policy import tiny_policy

LEVEL = "kinetix/cartpole_thrust"


def zero_chunks(td):
    return td.set("action_chunk", torch.zeros(*td.shape, 8, 6))


def corrected_env(head, obs_dim):
    correction = A2C2Correction(head, Normalizer(obs_dim), Normalizer(6))
    env = make_env(LEVEL, num_envs=2, seed=0)
    return TransformedEnv(env, Compose(correction, DelayedActionChunk(8, 4, delay=2, alignment="request")))


def test_transform_adds_its_residual_and_executed_action_shows_it():
    obs_dim = make_env(LEVEL, num_envs=1).observation_spec["observation"].shape[-1]
    head = A2C2Head(A2C2Config(obs_dim=obs_dim, action_dim=6))
    bias = torch.tensor([0.1, -0.2, 0.0, 0.0, 0.3, 0.05])
    head.mlp[-1].bias.data.copy_(bias)
    rollout = corrected_env(head, obs_dim).rollout(10, zero_chunks)
    assert torch.allclose(rollout["next", "executed_action"], bias.expand(2, 10, 6))


def test_head_sees_the_latest_observation_and_the_chunk_index():
    obs_dim = make_env(LEVEL, num_envs=1).observation_spec["observation"].shape[-1]
    head = A2C2Head(A2C2Config(obs_dim=obs_dim, action_dim=6))
    seen = []
    head.register_forward_hook(lambda module, inputs, output: seen.append((inputs[0].clone(), inputs[2].clone())))
    rollout = corrected_env(head, obs_dim).rollout(12, zero_chunks)
    indices = torch.stack([index[:, 0] for _, index in seen], -1)
    # chunk 0 (d = 0): 0..3; at t = 4 the d = 2 pending steps run chunk 0's 4, 5; then the new chunk from index d = 2
    assert indices[0].tolist() == [0, 1, 2, 3, 4, 5, 2, 3, 4, 5, 2, 3]
    observations = torch.stack([obs for obs, _ in seen], 1)
    assert torch.equal(observations, rollout["observation"])


def test_samples_pair_base_chunks_with_the_expert_actions():
    demos = TensorDict(observation=torch.randn(11, 5), action=torch.rand(11, 6),
                       episode=torch.tensor([0] * 6 + [1] * 5), batch_size=[11])
    policy = tiny_policy(horizon=4).fit_normalizers(demos["observation"], demos["action"])
    samples = a2c2_samples(demos, policy, torch.Generator().manual_seed(0))
    per_episode = lambda n: sum(min(4, n - t) for t in range(n))  # noqa: E731
    assert samples.shape[0] == per_episode(6) + per_episode(5)
    expert = policy.action_norm.normalize(demos["action"])
    obs = policy.obs_norm.normalize(demos["observation"])
    recovered = samples["base_action"] + samples["target"]
    for row in range(samples.shape[0]):
        match = (obs - samples["observation"][row]).abs().sum(-1) < 1e-6
        assert match.sum() == 1
        assert torch.allclose(recovered[row], expert[match][0], atol=1e-6)
    assert set(samples["index"].flatten().tolist()) == {0, 1, 2, 3}


def test_actor_corrections_share_the_head():
    policy = tiny_policy()
    actor = A2C2Actor(policy, A2C2Head(A2C2Config(obs_dim=5, action_dim=6)))
    first, second = actor.correction(), actor.correction()
    assert first is not second and first.head is second.head is actor.head
    assert actor.alignment == "request"
