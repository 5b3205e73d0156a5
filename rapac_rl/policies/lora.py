"""LoRA adapters on the linear projections of a frozen flow net, through peft.

peft is imported on first use (it takes seconds to import), so the executor and the
command-line ``--help`` stay fast.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from torch import nn

#: Every linear projection of :class:`~rapac_rl.policies.flow_mixer.FlowMixer`.
MIXER_LINEARS = (
    "action_proj", "obs_proj", "time_fc1", "time_fc2", "token_fc1", "token_fc2",
    "channel_fc1", "channel_fc2", "modulation", "final_modulation", "out_proj",
)


@dataclass(frozen=True)
class LoRAConfig:
    """Paper, Implementation Details: rank 16, alpha 16, dropout 0.05."""

    rank: int = 16
    alpha: int = 16
    dropout: float = 0.05
    targets: tuple[str, ...] = MIXER_LINEARS

    def to_dict(self) -> dict:
        return {**asdict(self), "targets": list(self.targets)}

    @classmethod
    def from_dict(cls, data: dict) -> LoRAConfig:
        return cls(**{**data, "targets": tuple(data["targets"])})


def add_lora(net: nn.Module, config: LoRAConfig) -> nn.Module:
    """Injects unmerged LoRA adapters into ``net`` in place and freezes everything else.

    Returns ``net``; only its ``lora_A`` / ``lora_B`` parameters then require grad.
    """
    from peft import LoraConfig, inject_adapter_in_model

    peft_config = LoraConfig(
        r=config.rank, lora_alpha=config.alpha, lora_dropout=config.dropout,
        target_modules=list(config.targets), bias="none",
    )
    inject_adapter_in_model(peft_config, net)
    for name, param in net.named_parameters():
        param.requires_grad_(is_lora_name(name))
    return net


def is_lora_name(name: str) -> bool:
    return ".lora_A." in name or ".lora_B." in name


def lora_layers(net: nn.Module) -> list[nn.Module]:
    """The adapter-carrying layers of ``net``."""
    return [m for m in net.modules() if hasattr(m, "lora_A") and hasattr(m, "enable_adapters")]


def set_lora_enabled(net: nn.Module, enabled: bool) -> None:
    """Switches every adapter of ``net`` on or off (off: each layer runs its frozen base layer only)."""
    for layer in lora_layers(net):
        layer.enable_adapters(enabled)


def lora_state_dict(net: nn.Module) -> dict:
    """The adapter weights of ``net`` (names as in ``net.state_dict()``)."""
    return {k: v for k, v in net.state_dict().items() if is_lora_name(k)}
