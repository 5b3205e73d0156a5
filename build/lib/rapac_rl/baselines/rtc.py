"""Real-Time Chunking: inference-time guidance of a frozen base policy toward the planned queue.

Flow bases are guided at each Euler step (RTC's own formulation); diffusion bases at each
denoising step, on the predicted clean sample ``x0`` (the same weighted error, pulled back
through ``x0``'s dependence on the noisy chunk, added to the predicted noise).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey

from rapac_rl.policies.diffusion_policy import DiffusionPolicy
from rapac_rl.policies.flow_policy import FlowPolicy
from rapac_rl.policies.generator_actor import ChunkGenerator, GeneratorActor

MASKS = ("soft", "hard")


@dataclass(frozen=True)
class RTCConfig:
    """RTC's settings on Kinetix: guidance clip ``beta``, execute horizon ``s = K``, prefix mask."""

    beta: float = 5.0
    execute: int = 4
    mask: str = "soft"

    def __post_init__(self):
        if self.mask not in MASKS:
            raise ValueError(f"mask must be one of {MASKS}, got mask={self.mask!r}")

    def to_dict(self) -> dict:
        return asdict(self)


def prefix_weights(delay: torch.Tensor, horizon: int, execute: int, mask: str = "soft") -> torch.Tensor:
    """Guidance weights ``[*B, H]`` over the chunk for delays ``[*B, 1]``.

    ``"soft"``: 1 on the first ``d`` actions, then ``c (e^c - 1) / (e - 1)`` with ``c``
    falling linearly to 0 at index ``H - s``, 0 from there on; ``"hard"``: 1 on the first
    ``d``, 0 elsewhere.

    Examples:
        >>> import torch
        >>> [round(w, 3) for w in prefix_weights(torch.tensor([[1]]), 8, 4)[0].tolist()]
        [1.0, 0.488, 0.189, 0.041, 0.0, 0.0, 0.0, 0.0]
    """
    index = torch.arange(horizon, device=delay.device, dtype=torch.float32)
    d = delay.to(torch.float32)
    frozen = index < d
    if mask == "hard":
        return frozen.to(torch.float32)
    end = float(horizon - execute)
    c = ((end - index) / (end - d + 1)).clamp(min=0)
    decay = c * (torch.exp(c) - 1) / (math.e - 1)
    return torch.where(frozen, torch.ones_like(decay), torch.where(index < end, decay, 0.0))


def guidance_scale(t: float, beta: float) -> float:
    """``min(beta, (1 - t) / t * (t^2 + (1 - t)^2) / (1 - t)^2)`` (``beta`` at ``t = 0``)."""
    if t == 0:
        return beta
    return min(beta, (1 - t) / t * (t**2 + (1 - t) ** 2) / (1 - t) ** 2)


def diffusion_guidance_scale(alpha_bar: float, beta: float) -> float:
    """``min(beta, 1 / sqrt(1 - alpha_bar))``: the weight of the pulled-back error in epsilon units.

    The error's score-space weight is ``1 / r^2`` with PiGDM's ``r^2 = 1 - alpha_bar`` (the
    variance of ``x0`` given ``x_k`` under the prior), and ``eps = -sqrt(1 - alpha_bar) score``.
    """
    return beta if alpha_bar >= 1 else min(beta, 1 / math.sqrt(1 - alpha_bar))


def guided_flow_sample(policy: FlowPolicy, obs: torch.Tensor, noise: torch.Tensor, target: torch.Tensor,
                       weights: torch.Tensor, beta: float) -> torch.Tensor:
    """RTC's guided Euler integration of a flow policy toward ``target`` with per-entry ``weights``."""
    x, dt = noise, 1.0 / policy.steps
    for t in policy.times(noise.shape[:-2], noise.device):
        scale = guidance_scale(float(t.flatten()[0]) if t.numel() else 0.0, beta)
        with torch.enable_grad():
            x_in = x.detach().requires_grad_(True)
            v = policy.net(x_in, t, obs)
            x1 = x_in + (1 - t[..., None, None]) * v
            (pull,) = torch.autograd.grad(x1, x_in, weights * (target - x1))
        x = x + dt * (v.detach() + scale * pull)
    return x


def guided_diffusion_sample(policy: DiffusionPolicy, obs: torch.Tensor, noise: torch.Tensor, target: torch.Tensor,
                            weights: torch.Tensor, beta: float,
                            generator: torch.Generator | None = None) -> torch.Tensor:
    """RTC on a diffusion policy: at each denoising step, guidance on the predicted clean sample.

    With ``x0 = (x_k - sqrt(1 - abar_k) eps) / sqrt(abar_k)``, the weighted error
    ``W (Y - x0)`` is pulled back through ``x0``'s vector-Jacobian product with respect to
    ``x_k``: subtracting it from ``eps`` with weight :func:`diffusion_guidance_scale` moves
    ``x0`` by ``sqrt(1 - abar_k) / sqrt(abar_k)`` times as much. That move is taken within
    the range the sampler clips ``x0`` to (``[-1, 1]``), and the sampler steps with the
    noise that gives the moved ``x0``; so the guidance never steers ``x0`` where the
    sampler would clip it while its noise term kept the unclipped push (which makes DDIM
    diverge when the net's ``x0`` is poor at high noise).
    """
    scheduler = policy.inference_scheduler
    limit = scheduler.config.clip_sample_range if scheduler.config.clip_sample else math.inf
    x = noise
    for k in scheduler.timesteps:
        alpha_bar = float(scheduler.alphas_cumprod[k])
        signal, spread = math.sqrt(alpha_bar), math.sqrt(1 - alpha_bar)
        with torch.enable_grad():
            x_in = x.detach().requires_grad_(True)
            eps = policy.net(x_in, k, obs)
            x0 = (x_in - spread * eps) / signal
            (pull,) = torch.autograd.grad(x0, x_in, weights * (target - x0))
        x0, shift = x0.detach(), spread / signal * diffusion_guidance_scale(alpha_bar, beta) * pull
        moved = (x0 + shift).clamp(-limit, limit) - x0.clamp(-limit, limit)
        x = scheduler.step(eps.detach() - signal / spread * moved, k, x, generator=generator).prev_sample
    return x


class RTCActor(GeneratorActor):
    """The frozen base with RTC guidance toward ``("queue", "actions")`` at each request.

    Flow base: at each Euler step, with ``x1 = x_t + (1 - t) v(x_t)``, the weighted error
    ``W (Y - x1)`` against the normalized queue ``Y`` is pulled back through ``x1``'s
    vector-Jacobian product with respect to ``x_t`` and added to ``v`` with weight
    :func:`guidance_scale` (:func:`guided_flow_sample`). Diffusion base: the same on the
    predicted clean sample at each denoising step (:func:`guided_diffusion_sample`). ``W``
    is :func:`prefix_weights` for the request's delay times the queue mask. Executed with
    ``alignment="request"``.

    Args:
        policy: the frozen base (either family).
        config: beta, execute horizon and mask.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from rapac_rl.policies import FlowMixerConfig, FlowPolicy
        >>> actor = RTCActor(FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2)), RTCConfig())
        >>> td = TensorDict(observation=torch.randn(2, 3), pending={"delay": torch.tensor([[2], [1]])},
        ...                 queue={"actions": torch.zeros(2, 8, 2), "mask": torch.ones(2, 8, dtype=torch.bool)},
        ...                 batch_size=[2])
        >>> actor(td)["action_chunk"].shape
        torch.Size([2, 8, 2])
    """

    alignment = "request"

    def __init__(
        self,
        policy: ChunkGenerator,
        config: RTCConfig,
        *,
        observation_key: NestedKey | None = None,
        chunk_key: NestedKey = "action_chunk",
        queue_key: NestedKey = "queue",
        delay_key: NestedKey = ("pending", "delay"),
        noise_key: NestedKey | None = None,
        generator: torch.Generator | None = None,
        noise_scale: float = 1.0,
    ):
        super().__init__(policy, observation_key=observation_key, chunk_key=chunk_key,
                         noise_key=noise_key, generator=generator, noise_scale=noise_scale)
        self.config = config
        root = (queue_key,) if isinstance(queue_key, str) else tuple(queue_key)
        self.queue_keys = (root + ("actions",), root + ("mask",))
        self.delay_key = delay_key
        self.in_keys = [*self.in_keys, *self.queue_keys, delay_key]

    def generate(self, obs: torch.Tensor, noise: torch.Tensor, tensordict: TensorDictBase) -> torch.Tensor:
        policy, c = self.policy, self.config
        target = policy.action_norm.normalize(tensordict.get(self.queue_keys[0]))
        weights = prefix_weights(tensordict.get(self.delay_key), policy.config.horizon, c.execute, c.mask)
        weights = (weights * tensordict.get(self.queue_keys[1])).unsqueeze(-1)
        if policy.family == "dit":
            return guided_diffusion_sample(policy, obs, noise, target, weights, c.beta, self.generator)
        return guided_flow_sample(policy, obs, noise, target, weights, c.beta)
