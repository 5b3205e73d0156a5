"""RAPAC-DP on the diffusion transformer: exact bypass, pending-token masking, merging, what trains."""

import copy

import pytest
import torch
from tensordict import TensorDict

from rapac_rl.data.samples import sample_buffer
from rapac_rl.data.task_demos import load_task_demos
from rapac_rl.policies import DiffusionActor, PendingTokenEncoder, RAPACActor, RAPACConfig
from fitting import fit
from robomimic_demos import ACTION_DIM, OBS_DIM, write_tiny_hdf5
from test_dit_policy import tiny_dit

D_MAX = 7


def request_td(n: int = 4, d: int = 2) -> TensorDict:
    mask = torch.arange(D_MAX).expand(n, D_MAX) < d
    return TensorDict(
        observation_history=torch.randn(n, 2, OBS_DIM), noise=torch.randn(n, 16, ACTION_DIM),
        pending={"actions": torch.rand(n, D_MAX, ACTION_DIM) * mask.unsqueeze(-1), "mask": mask,
                 "delay": torch.full((n, 1), d)},
        batch_size=[n])


def trained_dit_rapac(tmp_path, variant="full", steps=3, sampler="ddpm"):
    """A tiny DiT base and a few steps of its pathway (DDPM sampling, so the step noise matters)."""
    torch.manual_seed(0)
    demos, _ = load_task_demos(write_tiny_hdf5(tmp_path / "demos.hdf5"))
    policy = tiny_dit(sampler).fit_normalizers(demos["observation"], demos["action"])
    base = copy.deepcopy(policy).eval()
    actor = RAPACActor(policy, RAPACConfig(variant=variant, max_delay=D_MAX), noise_key="noise")
    rb = sample_buffer(demos, 16, actor.config.train_max_delay, 32, policy.obs_norm, policy.action_norm,
                       obs_horizon=2)
    actor.train()
    fit(actor.trainable_parameters(), lambda: actor.loss(rb.sample()), steps, 1e-2)
    return actor.eval(), base


def chunk(actor, td, seed=0):
    actor.generator = torch.Generator().manual_seed(seed)
    return actor(td.clone())["action_chunk"]


def test_bypass_is_bit_exact_for_the_same_noise_and_the_pathway_is_on_at_every_delay(tmp_path):
    actor, base = trained_dit_rapac(tmp_path)
    base_actor = DiffusionActor(base, noise_key="noise")
    for d in range(D_MAX + 1):
        td = request_td(d=d)
        with actor.compensation(False):
            off = chunk(actor, td)
        assert torch.equal(off, chunk(base_actor, td))
        assert not torch.allclose(chunk(actor, td), off)  # d = 0 included
    assert actor._enabled


def test_invalid_pending_slots_do_not_change_the_chunk(tmp_path):
    actor, _ = trained_dit_rapac(tmp_path)
    for d in (0, 3):
        td = request_td(d=d)
        other = td.clone()
        other["pending", "actions"][~other["pending", "mask"]] = 5.0
        assert torch.equal(chunk(actor, other), chunk(actor, td))
    tokens, _ = actor.encoder(torch.randn(2, D_MAX, ACTION_DIM), torch.arange(D_MAX).expand(2, -1) < 2)
    assert tokens.shape == (2, D_MAX, 32) and torch.all(tokens[:, 2:] == 0) and torch.all(tokens[:, :2] != 0)


def test_an_executor_with_more_slots_than_d_max_gives_the_same_chunk(tmp_path):
    actor, _ = trained_dit_rapac(tmp_path)
    td = request_td(d=7)
    wider = td.clone()  # DelayedActionChunk(16, 8) offers K = 8 slots; the pathway has d_max = 7
    wider["pending"] = {"actions": torch.cat([td["pending", "actions"], torch.zeros(4, 1, ACTION_DIM)], 1),
                        "mask": torch.cat([td["pending", "mask"], torch.zeros(4, 1, dtype=torch.bool)], 1),
                        "delay": td["pending", "delay"]}
    assert torch.equal(chunk(actor, wider), chunk(actor, td))
    wider["pending", "mask"][:, -1] = True
    with pytest.raises(ValueError, match="more than max_delay=7 pending actions"):
        chunk(actor, wider)


def test_at_delay_zero_the_chunk_is_the_lora_adapted_base_without_tokens(tmp_path):
    actor, _ = trained_dit_rapac(tmp_path, sampler="ddim")
    td = request_td(d=0)
    obs = actor.policy.obs_norm.normalize(td["observation_history"])
    with torch.no_grad():
        lora_only = actor.policy.action_norm.denormalize(actor.policy.sample(obs, td["noise"]))
    assert torch.allclose(chunk(actor, td), lora_only, atol=1e-5)


def test_only_tokens_and_lora_train_and_the_base_is_unchanged(tmp_path):
    actor, base = trained_dit_rapac(tmp_path)
    assert isinstance(actor.encoder, PendingTokenEncoder)
    trainable = {n for n, p in actor.named_parameters() if p.requires_grad}
    assert trainable and all(".lora_" in n or n.startswith("encoder.") for n in trainable)
    frozen = {k.replace(".base_layer", ""): v for k, v in actor.policy.net.state_dict().items() if ".lora_" not in k}
    assert frozen.keys() == base.net.state_dict().keys()
    assert all(torch.equal(frozen[k], v) for k, v in base.net.state_dict().items())
    assert actor.config.lora.targets == actor.policy.lora_targets  # resolved from the base


def test_merged_copy_is_close_to_the_unmerged_actor(tmp_path):
    actor, _ = trained_dit_rapac(tmp_path)
    merged = actor.merged()
    for d in (0, 4, 7):
        td = request_td(d=d)
        assert torch.allclose(chunk(merged, td), chunk(actor, td), atol=1e-5)


def test_the_delay_variant_reads_the_mask_and_not_the_actions(tmp_path):
    actor, _ = trained_dit_rapac(tmp_path, variant="delay")
    td = request_td(d=3)
    other = td.clone()
    other["pending", "actions"] = torch.where(td["pending", "mask"].unsqueeze(-1), td["pending", "actions"] + 1.0,
                                              td["pending", "actions"])
    assert torch.equal(chunk(actor, other), chunk(actor, td))
    assert not torch.allclose(chunk(actor, request_td(d=4)), chunk(actor, td))
    full, _ = trained_dit_rapac(tmp_path, variant="full")
    assert not torch.allclose(chunk(full, other), chunk(full, td))


@pytest.mark.parametrize("variant, alignment, pending", [("lora", "request", False), ("target", "response", False),
                                                         ("delay", "response", True), ("full", "response", True)])
def test_variants(variant, alignment, pending):
    actor = RAPACActor(tiny_dit(), RAPACConfig(variant=variant, max_delay=D_MAX))
    assert actor.alignment == alignment
    assert (actor.encoder is not None) == pending
    assert actor.in_keys[0] == "observation_history"
    assert (("pending", "actions") in actor.in_keys) == pending
    assert actor.config.train_max_delay == (0 if variant == "lora" else D_MAX)
