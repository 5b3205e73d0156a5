"""Checkpoints: bit-exact round trips, adapters tied to their base, task checks, atomic writes."""

import pytest
import torch

from rapac_rl.baselines import A2C2Actor, A2C2Config, A2C2Head, RTCActor, RTCConfig
from rapac_rl.methods import load_actor
from rapac_rl.policies import CheckpointError, FlowActor, RAPACActor, read_checkpoint, save_checkpoint
from test_flow_policy import tiny_policy
from test_rapac import request_td, trained_rapac

TASK = "kinetix/cartpole_thrust"


def save_base(path, policy, task=TASK):
    return save_checkpoint(path, kind="base", task=task, spec=policy.spec(), state=policy.state_dict())


def queue_request_td():
    td = request_td(d=2)
    td.set(("queue", "actions"), torch.rand(4, 8, 6))
    td.set(("queue", "mask"), torch.ones(4, 8, dtype=torch.bool))
    return td


def chunk(actor, td):
    return actor(td.clone())["action_chunk"]


def test_base_and_rtc_round_trip_bit_for_bit(tmp_path):
    policy = tiny_policy()
    for p in policy.net.parameters():
        torch.nn.init.normal_(p, std=0.1)
    path = save_base(tmp_path / "base.pt", policy)
    td = queue_request_td()
    loaded = load_actor(path, noise_key="noise")
    assert type(loaded) is FlowActor and loaded.checkpoint == str(path) and loaded.alignment == "request"
    policy.eval().requires_grad_(False)  # as loaded actors are (grad-enabled weights may take other CPU kernels)
    assert torch.equal(chunk(loaded, td), chunk(FlowActor(policy, noise_key="noise"), td))
    rtc = load_actor(path, rtc=RTCConfig(mask="hard"), noise_key="noise")
    assert isinstance(rtc, RTCActor)
    assert torch.equal(chunk(rtc, td), chunk(RTCActor(policy, RTCConfig(mask="hard"), noise_key="noise"), td))
    assert not list(tmp_path.glob(".*tmp*"))  # atomic write left no temporary file
    data = torch.load(path, weights_only=True)
    assert data["kind"] == "base" and data["task"] == TASK


@pytest.mark.parametrize("variant", ["full", "target"])
def test_rapac_round_trip_stores_only_the_pathway(tmp_path, variant):
    actor, base = trained_rapac(tmp_path / "demos", variant=variant)
    base_path = save_base(tmp_path / "base.pt", base)
    path = save_checkpoint(tmp_path / "rapac.pt", kind="rapac", task=TASK, spec=actor.config.to_dict(),
                           state=actor.pathway_state_dict(), base=base_path)
    data = read_checkpoint(path)
    assert all(k.startswith(("lora.", "encoder.")) for k in data["state"])
    assert data["base"]["hash"] == read_checkpoint(base_path)["hash"]
    loaded = load_actor(path, noise_key="noise")
    assert isinstance(loaded, RAPACActor) and loaded.config.variant == variant
    td = request_td(d=3)
    assert torch.equal(chunk(loaded, td), chunk(actor, td))
    with loaded.compensation(False), actor.compensation(False):
        assert torch.equal(chunk(loaded, td), chunk(actor, td))


def test_a2c2_round_trip(tmp_path):
    policy = tiny_policy()
    base_path = save_base(tmp_path / "base.pt", policy)
    head = A2C2Head(A2C2Config(obs_dim=5, action_dim=6))
    torch.nn.init.normal_(head.mlp[-1].weight)
    path = save_checkpoint(tmp_path / "a2c2.pt", kind="a2c2", task=TASK, spec=head.config.to_dict(),
                           state=head.state_dict(), base=base_path)
    loaded = load_actor(path)
    assert isinstance(loaded, A2C2Actor)
    args = (torch.randn(3, 5), torch.randn(3, 6), torch.tensor([[0], [3], [7]]))
    assert torch.equal(loaded.head(*args), head(*args))


def test_wrong_base_and_wrong_task_raise_errors_naming_both(tmp_path):
    actor, base = trained_rapac(tmp_path / "demos")
    base_path = save_base(tmp_path / "base.pt", base)
    path = save_checkpoint(tmp_path / "rapac.pt", kind="rapac", task=TASK, spec=actor.config.to_dict(),
                           state=actor.pathway_state_dict(), base=base_path)
    other = save_base(tmp_path / "other.pt", tiny_policy())
    with pytest.raises(CheckpointError, match="trained on base .*base.pt.*other.pt") as error:
        load_actor(path, base=other)
    assert read_checkpoint(base_path)["hash"][:16] in str(error.value)
    with pytest.raises(CheckpointError, match="'kinetix/cartpole_thrust', not for task 'kinetix/catapult'"):
        load_actor(path, task="kinetix/catapult")
    elsewhere = save_base(tmp_path / "catapult.pt", base, task="kinetix/catapult")
    with pytest.raises(CheckpointError, match="another base|for task"):
        load_actor(path, base=elsewhere)
    # a moved folder still finds its base through the relative path
    moved = tmp_path / "moved"
    moved.mkdir()
    for name in ("base.pt", "rapac.pt"):
        (tmp_path / name).rename(moved / name)
    assert isinstance(load_actor(moved / "rapac.pt"), RAPACActor)


def test_unknown_files_and_kinds_are_refused(tmp_path):
    torch.save({"weights": torch.zeros(1)}, tmp_path / "x.pt")
    with pytest.raises(CheckpointError, match="not a rapac_rl checkpoint"):
        read_checkpoint(tmp_path / "x.pt")
    path = save_base(tmp_path / "base.pt", tiny_policy())
    with pytest.raises(CheckpointError, match="is a 'base' checkpoint, expected a 'rapac' one"):
        read_checkpoint(path, kind="rapac")
