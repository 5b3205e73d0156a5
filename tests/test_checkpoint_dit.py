"""Checkpoints of diffusion-transformer bases and their adapters: rebuilt bit for bit, tied to their base."""

import pytest
import torch

from rapac_rl.baselines import A2C2Actor, A2C2Config, A2C2Head, RTCActor, RTCConfig
from rapac_rl.methods import load_actor
from rapac_rl.policies import CheckpointError, DiffusionActor, RAPACActor, read_checkpoint, save_checkpoint
from robomimic_demos import ACTION_DIM, OBS_DIM
from test_checkpoint import save_base
from test_dit_policy import tiny_dit
from test_flow_policy import tiny_policy
from test_rapac_dit import request_td, trained_dit_rapac

TASK = "robomimic/can"


def chunk(actor, td):
    actor.generator = torch.Generator().manual_seed(0)  # the DDPM step noise
    return actor(td.clone())["action_chunk"]


def test_base_and_rtc_round_trip_bit_for_bit(tmp_path):
    policy = tiny_dit("ddpm")
    path = save_base(tmp_path / "base.pt", policy, task=TASK)
    data = torch.load(path, weights_only=True)
    assert data["spec"]["family"] == "dit" and data["spec"]["schedule"]["sampler"] == "ddpm"
    td = request_td(d=2)
    td.set(("queue", "actions"), torch.rand(4, 16, ACTION_DIM))
    td.set(("queue", "mask"), torch.ones(4, 16, dtype=torch.bool))
    loaded = load_actor(path, task=TASK, noise_key="noise")
    assert type(loaded) is DiffusionActor and loaded.alignment == "request"
    policy.eval().requires_grad_(False)
    assert torch.equal(chunk(loaded, td), chunk(DiffusionActor(policy, noise_key="noise"), td))
    rtc = load_actor(path, rtc=RTCConfig(mask="hard", execute=8), noise_key="noise")
    assert isinstance(rtc, RTCActor)
    assert torch.equal(chunk(rtc, td), chunk(RTCActor(policy, RTCConfig(mask="hard", execute=8), noise_key="noise"), td))


def test_rapac_and_a2c2_round_trip_and_refuse_another_base(tmp_path):
    actor, base = trained_dit_rapac(tmp_path / "demos")
    base_path = save_base(tmp_path / "base.pt", base, task=TASK)
    path = save_checkpoint(tmp_path / "rapac.pt", kind="rapac", task=TASK, spec=actor.config.to_dict(),
                           state=actor.pathway_state_dict(), base=base_path)
    assert all(k.startswith(("lora.", "encoder.")) for k in read_checkpoint(path)["state"])
    loaded = load_actor(path, noise_key="noise")
    assert isinstance(loaded, RAPACActor) and loaded.in_keys[0] == "observation_history"
    for d in (0, 5):
        td = request_td(d=d)
        assert torch.equal(chunk(loaded, td), chunk(actor, td))
        with loaded.compensation(False), actor.compensation(False):
            assert torch.equal(chunk(loaded, td), chunk(actor, td))
    other_dit = save_base(tmp_path / "other.pt", tiny_dit(), task=TASK)
    flow = save_base(tmp_path / "flow.pt", tiny_policy(), task=TASK)
    for wrong in (other_dit, flow):
        with pytest.raises(CheckpointError, match="another base"):
            load_actor(path, base=wrong)

    head = A2C2Head(A2C2Config(obs_dim=OBS_DIM, action_dim=ACTION_DIM, horizon=16))
    torch.nn.init.normal_(head.mlp[-1].weight)
    a2c2 = save_checkpoint(tmp_path / "a2c2.pt", kind="a2c2", task=TASK, spec=head.config.to_dict(),
                           state=head.state_dict(), base=base_path)
    loaded = load_actor(a2c2)
    assert isinstance(loaded, A2C2Actor) and loaded.policy.family == "dit"
    args = (torch.randn(3, OBS_DIM), torch.randn(3, ACTION_DIM), torch.tensor([[0], [3], [15]]))
    assert torch.equal(loaded.head(*args), head(*args))
