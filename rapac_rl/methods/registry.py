"""The registry of methods and trainings that ``python -m rapac_rl.train``, ``.eval``, ``.export``
and ``scripts/pipeline.sh`` read.

A :class:`Method` is what the evaluation compares: its name (on the command line, in the
results and, when it trains its own checkpoint, its checkpoint folder), the alignment its
chunks need, how it loads into an actor, and the transform it needs inside the executor.
A :class:`Training` is what ``python -m rapac_rl.train <name>`` runs: the base, or a
method's own checkpoint on a frozen base. Nothing here imports torch; a method's file
imports what it needs when it is built or trained.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from tensordict.nn import TensorDictModuleBase
    from torchrl.envs import Transform

    from rapac_rl.cli.train import TrainConfig
    from rapac_rl.policies.generator_actor import ChunkGenerator, GeneratorActor


@dataclass(frozen=True)
class MethodContext:
    """What building a method for one rollout depends on."""

    task: str
    seed: int
    horizon: int
    execute: int
    checkpoints: Path | tuple[Path, ...]
    """The root of the checkpoint folders, or several: a seed's folder is taken from the first that holds it."""
    noise_scale: float = 1.0
    sampler: tuple[str, int] | None = None
    """Diffusion bases: replaces the checkpoint's sampler, e.g. ``("ddpm", 100)``."""
    delay: int | None = None
    """The rollout's fixed link delay d (what a cell's ``--delays`` names); None where it varies."""


@dataclass
class BuiltMethod:
    """Everything a rollout of one method needs."""

    actor: TensorDictModuleBase
    alignment: str
    checkpoint: str | None = None
    corrector: Callable[[], Transform] | None = field(default=None)
    """Builds, for each env, the transform placed inside the executor, before it: A2C2's per-step
    correction and the observation history the actor reads, where it needs them."""
    sampler: str | None = None
    """A diffusion base's sampler as ``"<name>:<steps>"`` (e.g. ``"ddim:10"``); None for other policies."""


@dataclass
class Job:
    """One training's trained module, its batches, loss and checkpoint payload (:attr:`Training.job` builds it)."""

    module: Any
    params: list
    buffer: Any
    loss: Callable[[Any], Any]
    spec: dict
    """The checkpoint's ``spec``: a resumed run must have the same."""
    state: Callable[[], dict]
    """The weights to save."""
    load_state: Callable[[dict], None]
    """Restores :attr:`state` from a checkpoint."""
    base: str | None = None
    """The base checkpoint it trains on (None for the base itself)."""


TRAINING_DATA = MappingProxyType({"action_key": "action", "episodes": None, "successful_only": False})
"""The settings that choose any training's data, with the values of runs saved before they existed."""


@dataclass(frozen=True)
class Training:
    """How ``python -m rapac_rl.train <name>`` trains a checkpoint, and how a checkpoint of its kind loads.

    Examples:
        >>> from rapac_rl.methods import trainings
        >>> [(name, t.kind, t.needs_base) for name, t in trainings().items()][:2]
        [('base', 'base', False), ('a2c2', 'a2c2', True)]
    """

    kind: str
    """The checkpoint's ``kind`` entry (several trainings may write one kind: RAPAC's variants)."""
    description: str
    job: Callable[[TrainConfig, Any, Any], Job]
    """``job(config, demos, generator)``: the trained module and its loss, on the demonstrations."""
    actor: Callable[..., GeneratorActor]
    """``actor(data, policy, **keys)``: the actor a checkpoint of this kind rebuilds, from its data
    (:func:`~rapac_rl.policies.read_checkpoint`) and its frozen base policy (for a base checkpoint,
    its own), with the :class:`~rapac_rl.policies.GeneratorActor` keyword arguments."""
    needs_base: bool = True
    """Trains on a frozen base checkpoint (``--base``)."""
    data: Mapping[str, object] = field(default_factory=lambda: TRAINING_DATA)
    """The settings that choose its training data: a resumed run must keep them (value: the one
    of runs saved before the setting existed)."""
    options: tuple[str, ...] = ()
    """Settings only this training reads (e.g. ``noise_scale``): given to another, they are refused."""
    fixed: Mapping[str, object] = field(default_factory=dict)
    """Settings this training fixes (RAPAC's ``variant``): ``python -m rapac_rl.train rapac --variant
    lora`` picks the training of the same kind that fixes ``variant="lora"``."""


@dataclass(frozen=True)
class Method:
    """One method the evaluation compares, declared in one file and registered with :func:`register`.

    Examples:
        >>> from rapac_rl.methods import methods_for
        >>> a2c2 = methods_for("kinetix/cartpole_thrust")["a2c2"]
        >>> a2c2.label, a2c2.alignment, a2c2.folder, a2c2.training is not None
        ('A2C2', 'request', 'a2c2', True)
        >>> methods_for("kinetix/cartpole_thrust")["rtc"].folder
        'base'
    """

    name: str
    """The id of the command line and the results; the checkpoint folder of a method with a :attr:`training`."""
    label: str
    """The name tables and plots show."""
    description: str
    alignment: str
    """How the executor installs its chunks: ``"request"`` or ``"response"``."""
    tasks: tuple[str, ...]
    """The tasks it runs on: task names, or family prefixes ending in ``/`` (``"kinetix/"``)."""
    load: Callable[[MethodContext, Path | None], TensorDictModuleBase]
    """``load(ctx, checkpoint)``: its actor for one rollout, from the checkpoint file (None for a
    method without one)."""
    training: Training | None = None
    """How its own checkpoint (``CHECKPOINTS/<task>/seed<s>/<name>/final.pt``) is trained."""
    reuses: str | None = None
    """The checkpoint folder of another training it loads instead of one of its own: ``"base"``
    (``.../base/final.pt``) or another method's name."""
    corrector: Callable[[Any], Callable[[], Transform]] | None = None
    """``corrector(actor)``: builds, for each env, a transform it needs inside the executor, before
    it (A2C2's per-step correction)."""
    default: bool = True
    """Compared when ``--methods`` is not given."""

    @property
    def folder(self) -> str | None:
        """The checkpoint folder it loads: its own name, the one it :attr:`reuses`, or None (a scripted method)."""
        return self.name if self.training is not None else self.reuses

    def runs_on(self, task: str) -> bool:
        return any(task == t or (t.endswith("/") and task.startswith(t)) for t in self.tasks)

    def build(self, ctx: MethodContext) -> BuiltMethod:
        """Its actor for a rollout on ``ctx.task``, with what the executor needs beside it."""
        from rapac_rl.policies.chunk_actor import ChunkActor

        path = None
        if self.folder is not None:
            path = checkpoint_path(ctx, self.folder)
            if not path.exists():
                raise FileNotFoundError(
                    f"no checkpoint for {self.folder!r} on {ctx.task} seed {ctx.seed}: {path} is missing; "
                    f"train it with python -m rapac_rl.train (see docs/results/kinetix.md)")
        actor = self.load(ctx, path)
        alignment = getattr(actor, "alignment", self.alignment)
        if alignment != self.alignment:
            raise ValueError(f"{path} gives a {alignment}-aligned actor, but method {self.name!r} is "
                             f"{self.alignment}-aligned: the checkpoint in its folder is another method's")
        policy = getattr(actor, "policy", None)
        schedule = getattr(policy, "schedule", None)
        sampler = f"{schedule.sampler}:{schedule.inference_steps}" if schedule is not None else None
        correction = self.corrector(actor) if self.corrector is not None else None
        frames = getattr(policy, "obs_horizon", 1)
        env_side = correction if frames == 1 else functools.partial(
            _history_and_correction, frames, actor.observation_key, correction)
        return BuiltMethod(ChunkActor(actor), self.alignment, None if path is None else str(path), env_side, sampler)


def _history_and_correction(frames: int, history_key: str, correction: Callable[[], Transform] | None) -> Transform:
    """An :class:`~rapac_rl.transforms.ObservationHistory` of ``frames``, then the correction if any
    (a module-level function, so that collector workers can unpickle it)."""
    from torchrl.envs import Compose

    from rapac_rl.transforms import ObservationHistory

    history = ObservationHistory(frames, out_key=history_key)
    return Compose(history, correction()) if correction is not None else history


def checkpoint_path(ctx: MethodContext, folder: str) -> Path:
    """Where the train command's final checkpoint in ``folder`` for this task and seed lies.

    With several roots, the first that holds this task's seed folder (a seed's checkpoints all
    come from one root); the first root where none does.

    Examples:
        >>> from pathlib import Path
        >>> ctx = MethodContext("kinetix/catapult", 1, 8, 4, (Path("/nowhere"), Path("/neither")))
        >>> checkpoint_path(ctx, "rapac").as_posix()
        '/nowhere/kinetix_catapult/seed1/rapac/final.pt'
    """
    roots = ctx.checkpoints if isinstance(ctx.checkpoints, tuple) else (ctx.checkpoints,)
    seed_dir = Path(ctx.task.replace("/", "_")) / f"seed{ctx.seed}"
    root = next((r for r in roots if (r / seed_dir).is_dir()), roots[0])
    return root / seed_dir / folder / "final.pt"


_METHODS: list[Method] = []
_TRAININGS: dict[str, Training] = {}


def register(method: Method) -> Method:
    """Adds ``method`` (and its training, under its name) to the registry; returns it.

    Raises ValueError where a method of the same name already runs on one of its tasks.
    """
    clash = [m for m in _METHODS if m.name == method.name
             and (any(map(m.runs_on, method.tasks)) or any(map(method.runs_on, m.tasks)))]
    if clash:
        raise ValueError(f"a method {method.name!r} is already registered for {clash[0].tasks}")
    if method.training is not None:
        register_training(method.name, method.training)
    _METHODS.append(method)
    return method


def register_training(name: str, training: Training) -> Training:
    """Adds a training that is no method of its own (the base) under ``name``; returns it."""
    if name in _TRAININGS:
        raise ValueError(f"a training {name!r} is already registered")
    _TRAININGS[name] = training
    return training


def unregister(name: str) -> None:
    """Removes the methods and the training called ``name`` (tests register toy methods)."""
    _METHODS[:] = [m for m in _METHODS if m.name != name]
    _TRAININGS.pop(name, None)


def methods_for(task: str) -> dict[str, Method]:
    """The methods that run on ``task``, by name, in registration order (the paper's)."""
    found = {m.name: m for m in _METHODS if m.runs_on(task)}
    if not found:
        families = sorted({t for m in _METHODS for t in m.tasks})
        raise ValueError(f"no evaluation methods for task {task!r}; methods exist for: {', '.join(families)}")
    return found


def all_methods() -> list[Method]:
    """Every registered method, in registration order."""
    return list(_METHODS)


def default_methods(task: str) -> list[str]:
    """The methods ``python -m rapac_rl.eval`` compares on ``task`` when ``--methods`` is not given."""
    return [name for name, m in methods_for(task).items() if m.default]


def ablation_rows(task: str) -> list[tuple[str, str]]:
    """The cumulative rows of the paper's Table I on ``task``: (label, method)."""
    from rapac_rl.profiles import profile

    return list(profile(task).ablation)


def trainings() -> dict[str, Training]:
    """Every training ``python -m rapac_rl.train`` runs, by name (the checkpoint folder it fills)."""
    return dict(_TRAININGS)


def training_of_kind(kind: str) -> Training:
    """The first registered training that writes checkpoints of ``kind``: it knows how they load."""
    for training in _TRAININGS.values():
        if training.kind == kind:
            return training
    from rapac_rl.policies.checkpoint import CheckpointError

    raise CheckpointError(f"no registered method loads checkpoints of kind {kind!r}; known kinds: "
                          f"{sorted({t.kind for t in _TRAININGS.values()})}")


def load_actor(
    path: str | Path,
    *,
    task: str | None = None,
    base: str | Path | None = None,
    rtc=None,
    noise_key=None,
    generator=None,
    noise_scale: float = 1.0,
    sampler: tuple[str, int] | None = None,
) -> GeneratorActor:
    """Rebuilds the actor a checkpoint was trained as, in eval mode (the training of its kind says how).

    - ``base`` checkpoint: a :class:`~rapac_rl.policies.FlowActor` or
      :class:`~rapac_rl.policies.DiffusionActor` (Naive), or with
      ``rtc=RTCConfig(...)`` an :class:`~rapac_rl.baselines.RTCActor` on it;
    - ``rapac``: a :class:`~rapac_rl.policies.RAPACActor` of its variant on its base;
    - ``a2c2``: an :class:`~rapac_rl.baselines.A2C2Actor` (base chunks, plus ``correction()``).

    Every actor has ``alignment`` (how the executor must install its chunks),
    ``checkpoint`` (the file) and ``train_args`` (the training's resolved configuration, ``{}``
    where the file has none). Wrap it in :class:`~rapac_rl.policies.ChunkActor` for rollouts.

    Args:
        path: the checkpoint.

    Keyword Args:
        task: if given, the checkpoint must be for this task.
        base: for adapters, load onto this base file instead of the recorded one (it must
            be the same base: same hash).
        rtc: an :class:`~rapac_rl.baselines.RTCConfig` (base checkpoints only).
        noise_key, generator, noise_scale: as :class:`~rapac_rl.policies.GeneratorActor`.
        sampler: diffusion bases: ``(name, steps)`` replaces the sampler the checkpoint was
            saved with (:meth:`~rapac_rl.policies.DiffusionPolicy.use_sampler`), e.g.
            ``("ddpm", 100)``, the paper's.

    Examples:
        >>> import tempfile
        >>> from rapac_rl.policies import FlowMixerConfig, FlowPolicy, save_checkpoint
        >>> policy = FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2))
        >>> path = save_checkpoint(tempfile.mkdtemp() + "/base.pt", kind="base", task="kinetix/catapult",
        ...                        spec=policy.spec(), state=policy.state_dict())
        >>> type(load_actor(path)).__name__, load_actor(path).alignment
        ('FlowActor', 'request')
    """
    from rapac_rl.policies.checkpoint import CheckpointError, base_policy, read_checkpoint, resolve_base

    data = read_checkpoint(path, task=task)
    kind, keys = data["kind"], {"noise_key": noise_key, "generator": generator, "noise_scale": noise_scale}
    if rtc is not None and kind != "base":
        raise CheckpointError(f"RTC guides a base policy; {path} is a {kind!r} checkpoint")
    base_data = data if kind == "base" else resolve_base(path, data, base)[1]
    policy = base_policy(base_data, sampler)
    if rtc is not None:
        from rapac_rl.methods.rtc import rtc_actor

        actor = rtc_actor(data, policy, rtc, **keys)
    else:
        actor = training_of_kind(kind).actor(data, policy, **keys)
    actor.checkpoint = str(path)
    actor.train_args = data.get("train", {}).get("args", {})
    return actor.eval().requires_grad_(False)


def load_checkpoint(ctx: MethodContext, path: Path, **options) -> GeneratorActor:
    """:func:`load_actor` for a rollout on ``ctx``: the task checked, the sampler's noise seeded by
    ``ctx.seed`` at ``ctx.noise_scale``, and ``ctx.sampler``."""
    import torch

    return load_actor(path, task=ctx.task, generator=torch.Generator().manual_seed(ctx.seed),
                      noise_scale=ctx.noise_scale, sampler=ctx.sampler, **options)


def frozen_base(config: TrainConfig) -> ChunkGenerator:
    """The frozen base policy a training on ``--base`` adapts."""
    from rapac_rl.policies.checkpoint import load_policy

    return load_policy(config.base, task=config.task)
