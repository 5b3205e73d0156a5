"""The methods ``python -m rapac_rl.eval`` compares, and how each is built for a rollout.

A method gives a chunk actor, the alignment its chunks need, optionally a per-step
corrector placed inside the executor (A2C2), and the checkpoint it came from.

- ``gym/Pendulum-v1``: a scripted model-based planner (no learning), the default.
- ``kinetix/<level>`` and ``robomimic/<task>``: the learned policies, loaded from
  ``CHECKPOINTS/<task>/seed<s>/<method>/final.pt`` as ``python -m rapac_rl.train`` writes them
  (flow policies on Kinetix, diffusion transformers with a two-frame observation history on
  RoboMimic).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the command's --help lists the methods without importing torch
    from tensordict.nn import TensorDictModuleBase
    from torchrl.envs import Transform


@dataclass
class BuiltMethod:
    """Everything a rollout of one method needs."""

    actor: "TensorDictModuleBase"
    alignment: str
    checkpoint: str | None = None
    corrector: "Callable[[], Transform] | None" = field(default=None)
    """Builds, for each env, the transform placed inside the executor, before it: A2C2's per-step
    correction and the observation history the actor reads, where it needs them."""
    sampler: str | None = None
    """A diffusion base's sampler as ``"<name>:<steps>"`` (e.g. ``"ddim:10"``); None for other policies."""


@dataclass(frozen=True)
class Method:
    name: str
    """The id the command line and the results use."""
    label: str
    """The name tables and plots show."""
    description: str
    build: Callable[["MethodContext"], BuiltMethod]
    trained: str | None = None
    """The checkpoint it loads (``CHECKPOINTS/<task>/seed<s>/<trained>/final.pt``); None for scripted methods."""


@dataclass(frozen=True)
class MethodContext:
    task: str
    seed: int
    horizon: int
    execute: int
    checkpoints: Path
    noise_scale: float = 1.0
    sampler: tuple[str, int] | None = None
    """Diffusion bases: replaces the checkpoint's sampler, e.g. ``("ddpm", 100)``."""


# ---------------------------------------------------------------- Pendulum (scripted)
def _planner(pending_aware: bool, alignment: str) -> Callable[[MethodContext], BuiltMethod]:
    def build(ctx: MethodContext) -> BuiltMethod:
        from rapac_rl.policies import ChunkActor
        from rapac_rl.policies.scripted import PendulumChunkPlanner

        return BuiltMethod(ChunkActor(PendulumChunkPlanner(ctx.horizon, pending_aware=pending_aware)), alignment)

    return build


PENDULUM_METHODS = {
    m.name: m
    for m in (
        Method("naive", "Naive", "scripted planner, pending-blind, request-aligned (Naive async)",
               _planner(False, "request")),
        Method("pending-aware", "Pending-aware", "scripted planner rolled through the pending actions, "
               "response-aligned", _planner(True, "response")),
        Method("response-blind", "Response-blind", "scripted planner, pending-blind, response-aligned",
               _planner(False, "response")),
    )
}
PENDULUM_ABLATION = [
    ("Naive", "naive"),
    ("+ response-aligned target", "response-blind"),
    ("+ pending-action sequence", "pending-aware"),
]


# ---------------------------------------------------------------- learned policies
def checkpoint_path(ctx: MethodContext, trained: str) -> Path:
    """Where the train command's final checkpoint of ``trained`` for this task and seed lies."""
    return ctx.checkpoints / ctx.task.replace("/", "_") / f"seed{ctx.seed}" / trained / "final.pt"


def _learned(trained: str, rtc_mask: str | None = None) -> Callable[[MethodContext], BuiltMethod]:
    def build(ctx: MethodContext) -> BuiltMethod:
        import torch

        from rapac_rl.baselines.rtc import RTCConfig
        from rapac_rl.policies import ChunkActor, load_actor

        path = checkpoint_path(ctx, trained)
        if not path.exists():
            raise FileNotFoundError(
                f"no checkpoint for {trained!r} on {ctx.task} seed {ctx.seed}: {path} is missing; "
                f"train it with python -m rapac_rl.train (see docs/results/kinetix.md)"
            )
        rtc = RTCConfig(execute=ctx.execute, mask=rtc_mask) if rtc_mask else None
        generator = torch.Generator().manual_seed(ctx.seed)
        actor = load_actor(path, task=ctx.task, rtc=rtc, generator=generator, noise_scale=ctx.noise_scale,
                           sampler=ctx.sampler)
        if trained == "a2c2":
            _check_a2c2_noise_scale(actor, ctx.noise_scale)
        schedule = getattr(actor.policy, "schedule", None)
        sampler = f"{schedule.sampler}:{schedule.inference_steps}" if schedule is not None else None
        return BuiltMethod(ChunkActor(actor), actor.alignment, str(path), _env_side(actor), sampler)

    return build


def _check_a2c2_noise_scale(actor: "TensorDictModuleBase", noise_scale: float) -> None:
    """Warns where an A2C2 head learned to correct base chunks sampled at another noise scale."""
    import sys

    trained = actor.train_args.get("noise_scale", 1.0)
    if trained != noise_scale:
        print(f"warning: {actor.checkpoint} learned to correct base chunks sampled at noise scale {trained}, "
              f"now evaluated at {noise_scale}", file=sys.stderr)


def _env_side(actor: "TensorDictModuleBase") -> "Callable[[], Transform] | None":
    """What the actor needs before the executor: its observation history and A2C2's correction."""
    correction = getattr(actor, "correction", None)
    frames = actor.policy.obs_horizon
    if frames == 1:
        return correction
    return functools.partial(_history_and_correction, frames, actor.observation_key, correction)


def _history_and_correction(frames: int, history_key: str, correction: Callable[[], Transform] | None) -> Transform:
    """An :class:`~rapac_rl.transforms.ObservationHistory` of ``frames``, then the correction if any
    (a module-level function, so that collector workers can unpickle it)."""
    from torchrl.envs import Compose

    from rapac_rl.transforms import ObservationHistory

    history = ObservationHistory(frames, out_key=history_key)
    return Compose(history, correction()) if correction is not None else history


def _learned_method(name: str, label: str, description: str, trained: str, rtc_mask: str | None = None) -> Method:
    return Method(name, label, description, _learned(trained, rtc_mask), trained)


LEARNED_METHODS = {
    m.name: m
    for m in (
        _learned_method("naive", "Naive", "frozen base policy, request-aligned (Naive async)", "base"),
        _learned_method("rtc", "RTC", "RTC guidance on the frozen base (soft prefix weights), request-aligned",
                        "base", "soft"),
        _learned_method("rtc-hard", "RTC (hard mask)", "RTC guidance with a hard prefix mask, request-aligned",
                        "base", "hard"),
        _learned_method("a2c2", "A2C2", "frozen base + A2C2 per-step residual correction, request-aligned", "a2c2"),
        _learned_method("rapac", "RAPAC-DP", "RAPAC-DP: pending encoder + LoRA, response-aligned", "rapac"),
        _learned_method("rapac-lora", "+ LoRA", "ablation: LoRA on request-aligned targets, no pending input",
                        "rapac-lora"),
        _learned_method("rapac-target", "+ response-aligned target",
                        "ablation: LoRA on response-aligned targets, no pending input", "rapac-target"),
    )
}
"""In the paper's order: Naive, RTC, A2C2, RAPAC-DP, then the variants of Table I."""

LEARNED_ABLATION = [
    ("Naive", "naive"),
    ("+ LoRA", "rapac-lora"),
    ("+ response-aligned target", "rapac-target"),
    ("+ pending-action sequence", "rapac"),
]


def default_chunking(task: str) -> tuple[int, int]:
    """The chunk length H and the steps between requests K a task is evaluated with unless told otherwise."""
    return (16, 8) if task.startswith("robomimic/") else (8, 4)


def default_action_noise(task: str) -> float:
    """The executed-action noise std a task is evaluated with unless told otherwise."""
    if task.startswith("robomimic/"):
        return 0.0
    return 0.3 if task == "gym/Pendulum-v1" else 0.1


def default_noise_scale(task: str) -> float:
    """The scale of a learned policy's initial sampling noise a task is evaluated with unless told otherwise.

    Kinetix: 0, the flow policy's deterministic chunk. Its MPPI demonstrations vary from one
    plan to the next, so chunks sampled at scale 1 are that varied too, and the
    behaviour-cloned base fails several levels that it solves at scale 0 (docs/results/kinetix.md,
    "Sampling noise").
    """
    return 0.0 if task.startswith("kinetix/") else 1.0


def methods_for(task: str) -> dict[str, Method]:
    """The methods available on ``task``."""
    if task == "gym/Pendulum-v1":
        return PENDULUM_METHODS
    if task.startswith(("kinetix/", "robomimic/")):
        return LEARNED_METHODS
    raise ValueError(
        f"no evaluation methods for task {task!r}; available: gym/Pendulum-v1, kinetix/<level> and robomimic/<task>"
    )


def default_methods(task: str) -> list[str]:
    """The methods ``python -m rapac_rl.eval`` compares on ``task`` when ``--methods`` is not given."""
    return list(PENDULUM_METHODS) if methods_for(task) is PENDULUM_METHODS else ["naive", "rtc", "a2c2", "rapac"]


def ablation_rows(task: str) -> list[tuple[str, str]]:
    """The cumulative rows of the paper's Table I available on ``task``: (label, method)."""
    return PENDULUM_ABLATION if methods_for(task) is PENDULUM_METHODS else LEARNED_ABLATION
