"""RTC guidance on the frozen flow policy."""

import torch
from tensordict import TensorDict

from rapac_rl.baselines import RTCActor, RTCConfig, prefix_weights
from rapac_rl.policies import FlowActor
from synthetic_demos import ACTION_DIM, OBS_DIM
from test_flow_policy import tiny_policy


def policy_with_field():
    torch.manual_seed(0)
    policy = tiny_policy()
    for layer in (policy.net.out_proj, policy.net.final_modulation, *[b.modulation for b in policy.net.blocks]):
        torch.nn.init.normal_(layer.weight, std=0.2)
    return policy.eval()


def queue_td(n=16, d=2, value=0.8, mask=True):
    return TensorDict(
        observation=torch.randn(n, OBS_DIM), noise=torch.randn(n, 8, ACTION_DIM),
        pending={"delay": torch.full((n, 1), d)},
        queue={"actions": torch.full((n, 8, ACTION_DIM), value), "mask": torch.full((n, 8), mask)},
        batch_size=[n])


def test_prefix_weights():
    soft = prefix_weights(torch.tensor([[0], [2], [4]]), 8, 4)
    assert torch.all(soft[:, 4:] == 0)
    assert soft[1, :2].tolist() == [1.0, 1.0] and 0 < soft[1, 3] < soft[1, 2] < 1
    assert soft[2, :4].tolist() == [1.0] * 4
    hard = prefix_weights(torch.tensor([[3]]), 8, 4, "hard")
    assert hard.tolist() == [[1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]]


def test_beta_zero_and_empty_queue_give_the_base():
    policy = policy_with_field()
    base = FlowActor(policy, noise_key="noise")
    td = queue_td()
    expected = base(td.clone())["action_chunk"]
    assert torch.equal(RTCActor(policy, RTCConfig(beta=0.0), noise_key="noise")(td.clone())["action_chunk"], expected)
    empty = queue_td(mask=False)
    empty.update(td.select("observation", "noise"))
    assert torch.equal(RTCActor(policy, RTCConfig(), noise_key="noise")(empty)["action_chunk"], expected)


def test_hard_mask_pulls_the_first_d_actions_toward_the_queue():
    policy = policy_with_field()
    td, d = queue_td(d=2), 2
    target = td["queue", "actions"]
    base = FlowActor(policy, noise_key="noise")(td.clone())["action_chunk"]
    guided = RTCActor(policy, RTCConfig(mask="hard"), noise_key="noise")(td.clone())["action_chunk"]
    base_error = (base - target)[:, :d].abs().mean()
    guided_error = (guided - target)[:, :d].abs().mean()
    assert guided_error < 0.5 * base_error
    assert RTCActor.alignment == "request"
