"""RAPAC-DP: a frozen base policy (flow or diffusion) plus the compensation pathway (pending encoder + LoRA)."""

from __future__ import annotations

import contextlib
import copy
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torch import nn

from rapac_rl.policies.generator_actor import ChunkGenerator, GeneratorActor
from rapac_rl.policies.lora import (LoRAConfig, add_lora, composed_weights, lora_layers, lora_state_dict,
                                   merge_lora, set_lora_enabled)


@dataclass(frozen=True)
class Variant:
    """One row of the paper's Table I."""

    pending: bool
    """The pending-action encoder conditions the chunk."""
    shifted: bool
    """Trained on response-aligned (shifted) targets."""
    alignment: str
    """How the executor installs its chunks."""
    values: bool = True
    """The encoder reads the pending actions' values; False: only their validity mask, which tells it d."""


VARIANTS = {
    "lora": Variant(pending=False, shifted=False, alignment="request"),
    "target": Variant(pending=False, shifted=True, alignment="response"),
    "delay": Variant(pending=True, shifted=True, alignment="response", values=False),
    "full": Variant(pending=True, shifted=True, alignment="response"),
}
"""Table I's cumulative rows, and ``"delay"``: response-aligned targets told d (the mask) but not the actions."""


@dataclass(frozen=True)
class RAPACConfig:
    """The compensation pathway: which Table I variant, d_max, slot size (flow bases) and LoRA settings.

    ``lora.targets = None`` (the default) adapts every projection the base lists in its
    ``lora_targets``; the actor stores the resolved names in its ``config``.
    """

    variant: str = "full"
    max_delay: int = 4
    slot_dim: int = 64
    lora: LoRAConfig = field(default_factory=LoRAConfig)

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {sorted(VARIANTS)}, got variant={self.variant!r}")

    @property
    def spec(self) -> Variant:
        return VARIANTS[self.variant]

    @property
    def train_max_delay(self) -> int:
        """The largest delay of the training samples (0: request-aligned targets)."""
        return self.max_delay if self.spec.shifted else 0

    def to_dict(self) -> dict:
        return {"variant": self.variant, "max_delay": self.max_delay, "slot_dim": self.slot_dim,
                "lora": self.lora.to_dict()}

    @classmethod
    def from_dict(cls, data: dict) -> RAPACConfig:
        return cls(**{**data, "lora": LoRAConfig.from_dict(data["lora"])})


class RAPACActor(GeneratorActor):
    """A frozen base policy with RAPAC's compensation pathway, as a torchrl actor.

    The base is either family: a :class:`~rapac_rl.policies.FlowPolicy` (the encoder's
    feature is added to the mixer's input projection) or a
    :class:`~rapac_rl.policies.DiffusionPolicy` (one memory token per pending slot,
    appended to the transformer's condition memory); the base builds its own encoder
    (``policy.pending_encoder``) and takes the encoder's output as ``condition``.

    Reads the base's observation key and (variants ``"full"``, ``"delay"``) ``("pending", "actions" | "mask")``,
    writes ``"action_chunk"`` (env units). The pathway is on for every delay, ``d = 0``
    included; inside ``with actor.compensation(False):`` the adapters are off and the
    encoder is skipped, which gives the frozen base's chunk bit for bit for the same noise.
    LoRA stays unmerged (:meth:`merged` gives a folded copy for inference). Pending
    actions are normalized with the base's action normalizer and zeroed in the empty
    slots, as in training.

    With ``bypass_when_empty = True`` (a variant with an encoder, unmerged) the rows of a request
    with no pending action get the frozen base's chunk, bit for bit at ``d = 0`` where every
    row is empty (method ``rapac-bypass``). A batch that mixes empty and pending rows samples
    them as two batches, so a sampler that draws noise as it goes (DDPM) draws other noise.

    Args:
        policy: the base; LoRA is injected into ``policy.net`` in place and its weights freeze.
        config: the pathway.

    Keyword Args:
        as :class:`~rapac_rl.policies.generator_actor.GeneratorActor`, plus ``pending_key``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from rapac_rl.policies import FlowMixerConfig, FlowPolicy
        >>> actor = RAPACActor(FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2)), RAPACConfig(), noise_key="noise")
        >>> td = TensorDict(observation=torch.randn(2, 3), noise=torch.randn(2, 8, 2),
        ...                 pending={"actions": torch.randn(2, 4, 2), "mask": torch.ones(2, 4, dtype=torch.bool)},
        ...                 batch_size=[2])
        >>> on = actor(td.clone())["action_chunk"]
        >>> with actor.compensation(False):
        ...     off = actor(td.clone())["action_chunk"]
        >>> actor.alignment, on.shape
        ('response', torch.Size([2, 8, 2]))
        >>> from rapac_rl.policies import DiffusionPolicy, DiTConfig
        >>> dit = DiffusionPolicy(DiTConfig(obs_dim=3, action_dim=2, n_layer=1, n_emb=32))
        >>> RAPACActor(dit, RAPACConfig(max_delay=7)).in_keys
        ['observation_history', ('pending', 'actions'), ('pending', 'mask')]
    """

    def __init__(
        self,
        policy: ChunkGenerator,
        config: RAPACConfig,
        *,
        observation_key: NestedKey | None = None,
        chunk_key: NestedKey = "action_chunk",
        pending_key: NestedKey = "pending",
        noise_key: NestedKey | None = None,
        generator: torch.Generator | None = None,
        noise_scale: float = 1.0,
    ):
        super().__init__(policy, observation_key=observation_key, chunk_key=chunk_key,
                         noise_key=noise_key, generator=generator, noise_scale=noise_scale)
        if config.lora.targets is None:
            config = replace(config, lora=replace(config.lora, targets=tuple(policy.lora_targets)))
        self.config = config
        self.alignment = config.spec.alignment
        add_lora(policy.net, config.lora)
        self._adapters = lora_layers(policy.net)
        self.encoder = None
        if config.spec.pending:
            self.encoder = policy.pending_encoder(config)
            root = (pending_key,) if isinstance(pending_key, str) else tuple(pending_key)
            self.pending_keys = (root + ("actions",), root + ("mask",))
            self.in_keys = [*self.in_keys, *self.pending_keys]
        self._enabled = True
        self.is_merged = False
        self.bypass_when_empty = False

    def merged(self) -> RAPACActor:
        """A copy for inference with every LoRA update folded into its base weight (``W + (alpha/r) B A``).

        The pending encoder still runs. The copy shares nothing with this actor but the noise
        generator; it cannot bypass its pathway (``compensation(False)`` raises), since its
        base weights are no longer the frozen base's.
        """
        memo = {} if self.generator is None else {id(self.generator): self.generator}
        actor = copy.deepcopy(self, memo)
        actor.policy.net = merge_lora(actor.policy.net)
        actor._adapters = []
        actor.is_merged = True
        return actor

    @contextlib.contextmanager
    def compensation(self, enabled: bool) -> Iterator[RAPACActor]:
        """Within the block the pathway is on (``True``) or bypassed (``False``)."""
        previous = self._enabled
        self._set_enabled(enabled)
        try:
            yield self
        finally:
            self._set_enabled(previous)

    def _set_enabled(self, enabled: bool) -> None:
        if self.is_merged and not enabled:
            raise RuntimeError("a merged RAPACActor cannot bypass its pathway; use the unmerged actor")
        self._enabled = bool(enabled)
        set_lora_enabled(self.policy.net, self._enabled)

    def pending_condition(self, pending: torch.Tensor, mask: torch.Tensor) -> Any:
        """The encoder's output for the base (its ``condition``) from normalized, zero-padded pending actions.

        None without an encoder (variants ``"lora"`` and ``"target"``); variant ``"delay"``'s encoder
        sees zeros for the actions.
        """
        if self.encoder is None:
            return None
        return self.encoder(pending if self.config.spec.values else torch.zeros_like(pending), mask)

    def normalize_pending(self, pending: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Env-unit pending actions and their mask -> normalized actions (empty slots at exactly 0) and mask.

        An executor may offer more slots than the pathway's ``max_delay`` (its default
        d_max is K: 8 on RoboMimic, against the pathway's 7); the extra slots must be
        empty and are dropped.
        """
        slots = self.config.max_delay
        if mask.shape[-1] > slots:
            if mask[..., slots:].any():
                raise ValueError(f"a request has more than max_delay={slots} pending actions, the most this "
                                 "RAPAC pathway was trained for")
            pending, mask = pending[..., :slots, :], mask[..., :slots]
        normalized = self.policy.action_norm.normalize(pending)
        return torch.where(mask.unsqueeze(-1), normalized, torch.zeros_like(normalized)), mask

    def generate(self, obs: torch.Tensor, noise: torch.Tensor, tensordict: TensorDictBase) -> torch.Tensor:
        if not self._enabled:
            return self.policy.sample(obs, noise, generator=self.generator)
        if self.encoder is None:
            with composed_weights(self._adapters):
                return self.policy.sample(obs, noise, generator=self.generator)
        pending, mask = self.normalize_pending(tensordict.get(self.pending_keys[0]), tensordict.get(self.pending_keys[1]))
        if not self.bypass_when_empty:
            return self._compensated(obs, noise, pending, mask)
        empty = ~mask.any(-1)
        if not empty.any():
            return self._compensated(obs, noise, pending, mask)
        with self.compensation(False):
            if empty.all():
                return self.policy.sample(obs, noise, generator=self.generator)
            chunk = torch.empty_like(noise)
            chunk[empty] = self.policy.sample(obs[empty], noise[empty], generator=self.generator)
        chunk[~empty] = self._compensated(obs[~empty], noise[~empty], pending[~empty], mask[~empty])
        return chunk

    def _compensated(self, obs: torch.Tensor, noise: torch.Tensor, pending: torch.Tensor,
                     mask: torch.Tensor) -> torch.Tensor:
        with composed_weights(self._adapters):
            return self.policy.sample(obs, noise, self.pending_condition(pending, mask), generator=self.generator)

    def loss(self, batch: TensorDictBase, generator: torch.Generator | None = None) -> torch.Tensor:
        """The base's own loss (flow matching or noise prediction) on a batch of :mod:`rapac_rl.data.samples`.

        The batch is already normalized.
        """
        condition = self.pending_condition(batch.get(("pending", "actions")), batch.get(("pending", "mask")))
        return self.policy.loss(batch.get("observation"), batch.get(("target", "actions")), condition, generator)

    def trainable_parameters(self) -> list[nn.Parameter]:
        """The pathway's parameters: LoRA factors and the encoder."""
        params = [p for p in self.policy.net.parameters() if p.requires_grad]
        return params + ([] if self.encoder is None else list(self.encoder.parameters()))

    def pathway_state_dict(self) -> dict[str, torch.Tensor]:
        """Only the pathway's weights: ``lora.*`` and ``encoder.*``."""
        state = {f"lora.{k}": v for k, v in lora_state_dict(self.policy.net).items()}
        if self.encoder is not None:
            state.update({f"encoder.{k}": v for k, v in self.encoder.state_dict().items()})
        return state

    def load_pathway_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        lora = {k[len("lora."):]: v for k, v in state.items() if k.startswith("lora.")}
        missing, unexpected = self.policy.net.load_state_dict(lora, strict=False)
        missing = [k for k in missing if ".lora_" in k]
        if missing or unexpected:
            raise KeyError(f"LoRA weights do not match the net: missing {missing}, unexpected {unexpected}")
        if self.encoder is not None:
            self.encoder.load_state_dict({k[len("encoder."):]: v for k, v in state.items() if k.startswith("encoder.")})

    def parameter_report(self) -> dict[str, int | float]:
        """Counts: base (frozen net), LoRA, encoder, trainable total and its share of the base."""
        lora = sum(v.numel() for v in lora_state_dict(self.policy.net).values())
        base = sum(p.numel() for p in self.policy.net.parameters()) - lora
        encoder = 0 if self.encoder is None else sum(p.numel() for p in self.encoder.parameters())
        return {"base": base, "lora": lora, "encoder": encoder, "trainable": lora + encoder,
                "lora_share": lora / base, "trainable_share": (lora + encoder) / base}
