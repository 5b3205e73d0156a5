"""RAPAC-DP's compensation pathway: exact bypass, what trains, the Table I variants."""

import copy
import subprocess
import sys

import pytest
import torch
from tensordict import TensorDict

from rapac_rl.data.samples import sample_buffer
from rapac_rl.data.demos import load_demos
from rapac_rl.policies import FlowActor, FlowMixerConfig, FlowPolicy, RAPACActor, RAPACConfig
from fitting import fit
from synthetic_demos import ACTION_DIM, OBS_DIM, write_synthetic_demos
from test_flow_policy import tiny_policy


def request_td(n: int = 4, d: int = 2) -> TensorDict:
    mask = torch.arange(4).expand(n, 4) < d
    return TensorDict(
        observation=torch.randn(n, OBS_DIM), noise=torch.randn(n, 8, ACTION_DIM),
        pending={"actions": torch.rand(n, 4, ACTION_DIM) * mask.unsqueeze(-1), "mask": mask,
                 "delay": torch.full((n, 1), d)},
        batch_size=[n])


def trained_rapac(tmp_path, variant="full", steps=3):
    torch.manual_seed(0)
    demos, _ = load_demos(write_synthetic_demos(tmp_path, episodes=4))
    policy = tiny_policy().fit_normalizers(demos["observation"], demos["action"])
    for p in policy.net.out_proj.parameters():  # a base that is not the zero field
        torch.nn.init.normal_(p, std=0.1)
    base = copy.deepcopy(policy)
    actor = RAPACActor(policy, RAPACConfig(variant=variant), noise_key="noise")
    rb = sample_buffer(demos, 8, actor.config.train_max_delay, 32, policy.obs_norm, policy.action_norm)
    actor.train()
    fit(actor.trainable_parameters(), lambda: actor.loss(rb.sample()), steps, 1e-2)
    return actor.eval(), base


def test_bypass_is_bit_exact_and_the_pathway_is_on_at_every_delay(tmp_path):
    actor, base = trained_rapac(tmp_path)
    base_actor = FlowActor(base.eval(), noise_key="noise")
    for d in range(5):
        td = request_td(d=d)
        with actor.compensation(False):
            off = actor(td.clone())["action_chunk"]
        assert torch.equal(off, base_actor(td.clone())["action_chunk"])
        on = actor(td.clone())["action_chunk"]
        assert not torch.allclose(on, off)  # d = 0 included: the pathway stays on
    assert actor._enabled  # the context manager restored the state


def test_bypass_when_empty_gives_the_base_on_empty_rows_only(tmp_path):
    actor, base = trained_rapac(tmp_path)
    base_actor = FlowActor(base.eval(), noise_key="noise")
    mixed = torch.cat([request_td(3, d=0), request_td(3, d=2)])
    on = actor(mixed.clone())["action_chunk"]
    actor.bypass_when_empty = True
    bypassed = actor(mixed.clone())["action_chunk"]
    assert torch.equal(bypassed[:3], base_actor(mixed[:3].clone())["action_chunk"])
    assert torch.allclose(bypassed[3:], on[3:], atol=1e-6) and not torch.allclose(bypassed[:3], on[:3])
    assert torch.equal(actor(mixed[:3].clone())["action_chunk"], bypassed[:3])  # all rows empty: one base batch
    with pytest.raises(RuntimeError, match="cannot bypass"):
        actor.merged()(mixed.clone())


def test_only_encoder_and_lora_train_and_the_base_is_unchanged(tmp_path):
    actor, base = trained_rapac(tmp_path)
    trainable = {n for n, p in actor.named_parameters() if p.requires_grad}
    assert trainable and all(".lora_" in n or n.startswith("encoder.") for n in trainable)
    assert {id(p) for p in actor.trainable_parameters()} == {id(p) for p in actor.parameters() if p.requires_grad}
    frozen = {k.replace(".base_layer", ""): v for k, v in actor.policy.net.state_dict().items() if ".lora_" not in k}
    assert frozen.keys() == base.net.state_dict().keys()
    assert all(torch.equal(frozen[k], v) for k, v in base.net.state_dict().items())


@pytest.mark.parametrize("variant, alignment, pending", [("lora", "request", False), ("target", "response", False),
                                                         ("delay", "response", True), ("full", "response", True)])
def test_variants(variant, alignment, pending):
    actor = RAPACActor(tiny_policy(), RAPACConfig(variant=variant))
    assert actor.alignment == alignment
    assert (actor.encoder is not None) == pending
    assert (("pending", "actions") in actor.in_keys) == pending
    assert actor.config.train_max_delay == (0 if variant == "lora" else 4)


def test_paper_sized_pathway_counts():
    actor = RAPACActor(FlowPolicy(FlowMixerConfig.named("paper", obs_dim=108, action_dim=6)), RAPACConfig())
    report = actor.parameter_report()
    assert 0.085 < report["lora_share"] < 0.095  # the paper: 277K, 9.02%
    assert report["encoder"] == (7 * 64 + 64) + (4 * 64 * 8 * 256 + 8 * 256)
    assert report["trainable"] == sum(p.numel() for p in actor.trainable_parameters())


def test_peft_is_imported_lazily():
    code = ("import sys, rapac_rl.policies, rapac_rl.transforms, rapac_rl.baselines, rapac_rl.train; "
            "print('peft' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"


def test_lora_layers_match_peft_names_and_function(tmp_path):
    """The direct LoRA layer keeps peft's state-dict names and computes peft's LoRA (checkpoints unchanged)."""
    from peft import LoraConfig, inject_adapter_in_model

    actor, base = trained_rapac(tmp_path)
    lora = actor.config.lora
    reference = copy.deepcopy(base.net)
    inject_adapter_in_model(LoraConfig(r=lora.rank, lora_alpha=lora.alpha, lora_dropout=lora.dropout,
                                       target_modules=list(lora.targets), bias="none"), reference)
    assert set(reference.state_dict()) == set(actor.policy.net.state_dict())
    reference.load_state_dict(actor.policy.net.state_dict())
    reference.eval()
    x, t, obs = torch.randn(4, 8, ACTION_DIM), torch.rand(4), torch.randn(4, OBS_DIM)
    feature = torch.randn(4, 8, base.config.channels)
    assert torch.allclose(actor.policy.net(x, t, obs, feature), reference(x, t, obs, feature), atol=1e-5)


def test_both_association_orders_agree(tmp_path):
    from rapac_rl.policies.lora import LoRALinear, lora_layers

    actor, _ = trained_rapac(tmp_path)
    td = request_td(d=2)
    composed = actor(td.clone())["action_chunk"]
    LoRALinear.compose_factors = False
    try:
        factorized = actor(td.clone())["action_chunk"]
    finally:
        LoRALinear.compose_factors = True
    assert torch.allclose(composed, factorized, atol=1e-5)
    assert all(layer.lora_B.default.weight.abs().max() > 0 for layer in lora_layers(actor.policy.net))


def test_composed_weight_is_rebuilt_only_when_a_factor_changes(tmp_path, monkeypatch):
    from rapac_rl.policies.lora import LoRALinear, lora_layers

    actor, _ = trained_rapac(tmp_path)
    layers = lora_layers(actor.policy.net)
    calls = []
    original = LoRALinear.composed_weight
    monkeypatch.setattr(LoRALinear, "composed_weight", lambda self: calls.append(self) or original(self))
    td = request_td(d=2)
    first = actor(td.clone())["action_chunk"]
    actor(td.clone())
    assert len(calls) == len(layers)  # once per layer, not per Euler step or per chunk
    with torch.no_grad():
        layers[0].lora_B.default.weight.mul_(2.0)  # as an optimizer step would
    changed = actor(td.clone())["action_chunk"]
    assert len(calls) == len(layers) + 1 and not torch.equal(first, changed)


def test_merged_copy_folds_lora_and_keeps_the_encoder(tmp_path):
    from rapac_rl.policies.lora import lora_layers

    actor, _ = trained_rapac(tmp_path)
    merged = actor.merged()
    assert not lora_layers(merged.policy.net) and lora_layers(actor.policy.net)
    assert merged.encoder is not None and merged.encoder is not actor.encoder
    td = request_td(d=3)
    assert torch.allclose(merged(td.clone())["action_chunk"], actor(td.clone())["action_chunk"], atol=1e-5)
    with pytest.raises(RuntimeError, match="merged"):
        with merged.compensation(False):
            pass
    with actor.compensation(False):  # the original still bypasses
        off = actor(td.clone())["action_chunk"]
    assert not torch.allclose(off, merged(td.clone())["action_chunk"])
