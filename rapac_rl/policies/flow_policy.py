"""Flow-matching chunk policy: the base generator and its torchrl actor."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn

from rapac_rl.policies.flow_mixer import FlowMixer, FlowMixerConfig
from rapac_rl.policies.normalizer import Normalizer


class FlowPolicy(nn.Module):
    """A flow-matching generator of normalized action chunks ``[*B, H, A]``.

    Flow time runs from noise (``t = 0``) to data (``t = 1``): ``x_t = (1 - t) x_0 + t x_1``
    and the net regresses the velocity ``x_1 - x_0``. Sampling integrates ``steps`` Euler
    steps from the given noise. Observations and actions are normalized with the
    normalizers it carries (fit them on the demonstrations before training).

    Args:
        config: the velocity net's shape.
        steps: Euler steps at inference.
        obs_mode, action_mode: the normalizers' modes (``"meanstd"`` / ``"minmax"``).

    Examples:
        >>> import torch
        >>> policy = FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2, horizon=4))
        >>> _ = policy.fit_normalizers(torch.randn(100, 3), torch.rand(100, 2))
        >>> loss = policy.loss(torch.randn(16, 3), torch.randn(16, 4, 2))
        >>> policy.sample(torch.randn(5, 3), torch.randn(5, 4, 2)).shape
        torch.Size([5, 4, 2])
    """

    def __init__(
        self, config: FlowMixerConfig, steps: int = 5, obs_mode: str = "meanstd", action_mode: str = "minmax"
    ):
        super().__init__()
        self.config, self.steps = config, int(steps)
        self.net = FlowMixer(config)
        self.obs_norm = Normalizer(config.obs_dim, obs_mode)
        self.action_norm = Normalizer(config.action_dim, action_mode)

    def fit_normalizers(self, observations: torch.Tensor, actions: torch.Tensor) -> FlowPolicy:
        """Fits both normalizers on data ``[..., O]`` and ``[..., A]``; returns self."""
        self.obs_norm.fit(observations)
        self.action_norm.fit(actions)
        return self

    def loss(
        self,
        obs: torch.Tensor,
        target: torch.Tensor,
        feature: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Flow-matching loss on normalized observations ``[B, O]`` and target chunks ``[B, H, A]``."""
        noise = torch.randn(target.shape, generator=generator, device=target.device)
        t = torch.rand(target.shape[:-2], generator=generator, device=target.device)
        tt = t[..., None, None]
        x_t = (1 - tt) * noise + tt * target
        velocity = self.net(x_t, t, obs, feature)
        return nn.functional.mse_loss(velocity, target - noise)

    def times(self, batch_shape: torch.Size, device: torch.device) -> list[torch.Tensor]:
        """The Euler grid: flow times ``t_i = i / steps`` for ``i < steps``, each ``[*batch_shape]``."""
        return [torch.full(batch_shape, i / self.steps, device=device) for i in range(self.steps)]

    def sample(self, obs: torch.Tensor, noise: torch.Tensor, feature: torch.Tensor | None = None) -> torch.Tensor:
        """Integrates the flow from ``noise`` ``[*B, H, A]`` to a normalized chunk."""
        x, dt = noise, 1.0 / self.steps
        for t in self.times(noise.shape[:-2], noise.device):
            x = x + dt * self.net(x, t, obs, feature)
        return x

    def spec(self) -> dict:
        """The constructor arguments (JSON-able), as checkpoints store them."""
        return {"net": self.config.to_dict(), "steps": self.steps,
                "obs_mode": self.obs_norm.mode, "action_mode": self.action_norm.mode}

    @classmethod
    def from_spec(cls, spec: dict) -> FlowPolicy:
        return cls(FlowMixerConfig(**spec["net"]), spec["steps"], spec["obs_mode"], spec["action_mode"])


class FlowActor(TensorDictModuleBase):
    """A torchrl actor around a :class:`FlowPolicy`: reads ``"observation"``, writes ``"action_chunk"``.

    Chunks are in env units (de-normalized). Wrap it in
    :class:`~rapac_rl.policies.ChunkActor` to run it only at request steps. Executed with
    ``alignment="request"`` (the chunk starts at the request step).

    Args:
        policy: the generator.

    Keyword Args:
        observation_key: where the observation is read.
        chunk_key: where the chunk is written.
        noise_key: if set, the initial noise ``[*B, H, A]`` is read from this key (for exact
            comparisons); otherwise it is drawn with ``generator``.
        generator: the noise generator (the global one if None).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> policy = FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2))
        >>> actor = FlowActor(policy, noise_key="noise")
        >>> td = TensorDict(observation=torch.randn(4, 3), noise=torch.randn(4, 8, 2), batch_size=[4])
        >>> actor(td)["action_chunk"].shape
        torch.Size([4, 8, 2])
    """

    alignment = "request"

    def __init__(
        self,
        policy: FlowPolicy,
        *,
        observation_key: NestedKey = "observation",
        chunk_key: NestedKey = "action_chunk",
        noise_key: NestedKey | None = None,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        self.policy = policy
        self.observation_key, self.noise_key, self.generator = observation_key, noise_key, generator
        self.in_keys = [observation_key] + ([noise_key] if noise_key is not None else [])
        self.out_keys = [chunk_key]

    def noise(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The initial noise of the flow for the rows of ``tensordict``."""
        if self.noise_key is not None:
            return tensordict.get(self.noise_key)
        c = self.policy.config
        shape = (*tensordict.shape, c.horizon, c.action_dim)
        return torch.randn(shape, generator=self.generator, device=tensordict.device)

    def generate(self, obs: torch.Tensor, noise: torch.Tensor, tensordict: TensorDictBase) -> torch.Tensor:
        """A normalized chunk from normalized observations and noise (subclasses add conditioning)."""
        return self.policy.sample(obs, noise)

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = self.policy.obs_norm.normalize(tensordict.get(self.observation_key))
        chunk = self.generate(obs, self.noise(tensordict), tensordict)
        return tensordict.set(self.out_keys[0], self.policy.action_norm.denormalize(chunk))
