"""One frozen profile per task family: every default a family's entry points use, each in one place.

``python -m rapac_rl.train``, ``.eval``, ``.serve``, ``.demos``, ``.estimation_eval`` and
``scripts/pipeline.sh`` (through ``python -m rapac_rl.cli.profile``) read these values; a
flag or an environment variable overrides one for one run. The module imports nothing
beyond the standard library, so ``--help`` can show the values without loading torch.

Examples:
    >>> p = profile("robomimic/can")
    >>> (p.horizon, p.execute, p.max_delay, p.delays[-1], p.base_policy)
    (16, 8, 7, 7, 'dit')
    >>> profile("kinetix/catapult").base.lr, profile("robomimic/transport").sweep.base_bar_for("robomimic/transport")
    (0.0003, 0.6)
    >>> KINETIX.demonstrator_for("kinetix/mjc_walker"), KINETIX.demonstrator_for("kinetix/catapult")
    ('teacher', 'expert')
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace


@dataclass(frozen=True)
class Recipe:
    """How ``python -m rapac_rl.train`` optimises one kind of training: AdamW, a linear
    warm-up from 0, then a constant rate or a cosine decay to 0 at ``steps``."""

    steps: int
    batch_size: int
    lr: float
    weight_decay: float
    warmup_steps: int
    lr_schedule: str
    """``"constant"`` or ``"cosine"``."""
    ema: bool
    """Keep an exponential moving average of the trained weights and save it."""


@dataclass(frozen=True)
class DemoSource:
    """Where ``scripts/pipeline.sh`` keeps a family's demonstrations and how many ``python -m rapac_rl.demos`` records."""

    root: str
    """Folder of the demonstrations, one entry ``<task name><suffix>`` per task."""
    suffix: str
    """``""`` for a demonstrations folder (Kinetix), ``".hdf5"`` for a robomimic-layout file."""
    episodes: int
    """Demonstrations recorded by default."""
    expert_workers: int | None
    """Processes the expert runs in (``--workers`` without ``--from-record``); None: the expert runs in
    this process only."""
    replay_workers: int
    """Processes an action record is replayed in (``--from-record``)."""


@dataclass(frozen=True)
class Sweep:
    """The defaults of ``scripts/pipeline.sh``'s evaluation of one task."""

    episodes: int
    """Episodes per cell."""
    num_envs: int
    """Env copies per collector worker."""
    workers: int
    """Collector processes per evaluation."""
    export_to: str
    """Where finished trainings are exported without their training state and evaluated from ("": nowhere)."""
    base_bar: tuple[tuple[str, float], ...] = ()
    """Per task: the delay-free success the base must reach before any pathway is trained."""
    also: tuple[str, ...] = ("rapac-bypass",)
    """Methods evaluated beside the compared ones and Table I's, on checkpoints those train (measured options)."""

    def base_bar_for(self, task: str) -> float | None:
        """``task``'s bar, or None where the base is not checked."""
        return dict(self.base_bar).get(task)


@dataclass(frozen=True)
class TaskProfile:
    """The defaults of one task family (``kinetix``, ``robomimic``, ``gym``)."""

    family: str
    horizon: int
    """Chunk length H."""
    execute: int
    """Steps between requests K."""
    max_delay: int
    """d_max: the largest delay RAPAC's pathway is trained for."""
    delays: tuple[int, ...]
    """The delays d evaluated by default (0..K)."""
    action_noise: float
    """Std of the noise on every executed action."""
    noise_scale: float
    """Scale of a learned policy's initial sampling noise (0: the deterministic chunk)."""
    base_policy: str
    """The base policy family: ``"flow"`` (flow MLP-Mixer) or ``"dit"`` (diffusion transformer)."""
    base: Recipe
    """How the base is trained."""
    pathway: Recipe
    """How the pathways on a frozen base (RAPAC's, A2C2's head) are trained."""
    ablation: tuple[tuple[str, str], ...]
    """The cumulative rows of the paper's Table I: (row label, method)."""
    base_size: tuple[tuple[str, str], ...] = ()
    """Per task, the base's model size (``--size``) where it is not ``"cpu"``."""
    base_steps: tuple[tuple[str, int], ...] = ()
    """Per task, the base's optimizer steps where they are not ``base.steps``."""
    quaternion_features: bool = False
    """The base encodes the observation's quaternions sign-free (:func:`~rapac_rl.policies.normalizer.rotation_6d`)."""
    demos: DemoSource | None = None
    """None: the family has no demonstrations command."""
    sweep: Sweep | None = None
    """None: ``scripts/pipeline.sh`` does not run the family."""

    demonstrator: tuple[tuple[str, str], ...] = ()
    """Per task, whose episodes its bases clone where not the expert's: ``"teacher"``, a base cloned
    from the expert and sampled from zero noise (``scripts/kinetix_teacher.sh``; ``"expert"``:
    ``scripts/kinetix_protocol3.sh``). ``scripts/kinetix_recipe.sh`` runs a level by it."""

    def base_size_for(self, task: str) -> str:
        """The model size of ``task``'s base."""
        return dict(self.base_size).get(task, "cpu")

    def base_steps_for(self, task: str) -> int:
        """The optimizer steps of ``task``'s base."""
        return dict(self.base_steps).get(task, self.base.steps)

    def demonstrator_for(self, task: str) -> str:
        """``"teacher"`` or ``"expert"``: whose episodes ``task``'s bases clone."""
        return dict(self.demonstrator).get(task, "expert")


_FLOW_BASE = Recipe(steps=8000, batch_size=256, lr=3e-4, weight_decay=1e-4, warmup_steps=0, lr_schedule="constant",
                    ema=False)
_LEARNED_ABLATION = (("Naive", "naive"), ("+ LoRA", "rapac-lora"), ("+ response-aligned target", "rapac-target"),
                     ("+ pending-action sequence", "rapac"))

KINETIX = TaskProfile(
    family="kinetix", horizon=8, execute=4, max_delay=4, delays=(0, 1, 2, 3, 4),
    action_noise=0.1,  # RTC's
    noise_scale=1.0,  # the paper's and RTC's N(0, I); scale 0 is a measured variant (docs/results/kinetix.md,
    # "Sampling noise")
    # 8,000 steps left the bases at a third of grasp_easy's expert, 32,000 reach 0.7 of it (docs/results/kinetix.md,
    # "Longer base training")
    base_policy="flow", base=replace(_FLOW_BASE, steps=32_000),
    pathway=Recipe(steps=6000, batch_size=256, lr=3e-4, weight_decay=1e-4, warmup_steps=0, lr_schedule="constant",
                   ema=False),
    ablation=_LEARNED_ABLATION,
    # the levels whose teacher-cloned base is the better one at N(0, I): grasp_easy 0.97 against 0.70, catcher_v3
    # 0.58 against 0.47, mjc_walker 0.68 (cpu size) against 0.37, car_launch 0.75 against 0.16; on
    # chain_lander 0.95 against 0.87; on catapult the expert-cloned base is (0.67 against 0.54), and mjc_half_cheetah's
    # teacher fails; mjc_swimmer's two are level (1.00), and the teacher's labels, functions of the state as RTC's RL
    # experts' are, decide (docs/results/kinetix.md, "Teacher demonstrations")
    demonstrator=tuple((f"kinetix/{level}", "teacher") for level in ("grasp_easy", "catcher_v3", "mjc_walker",
                                                                     "car_launch", "mjc_swimmer", "chain_lander")),
    demos=DemoSource(root="data/demos", suffix="", episodes=500, expert_workers=1, replay_workers=1),
    # the two ways of bypassing the pathway differ in each episode's first chunk at d >= 1, by several standard errors
    # on car_launch and chain_lander (docs/results/kinetix.md, "Issue 19's headline")
    sweep=Sweep(episodes=100, num_envs=25, workers=1, export_to="", also=("rapac-bypass", "rapac-bypass-d0")),
)
ROBOMIMIC = TaskProfile(
    family="robomimic", horizon=16, execute=8, max_delay=7, delays=tuple(range(8)), action_noise=0.0, noise_scale=1.0,
    base_policy="dit",
    # Diffusion Policy's 1e-4 / 256 / 500 is far from done in a CPU's budget (docs/results/robomimic.md)
    base=Recipe(steps=10_000, batch_size=128, lr=5e-4, weight_decay=1e-3, warmup_steps=250, lr_schedule="cosine",
                ema=True),
    # 1,500 steps at 1e-4 left RAPAC-DP 0.22 below Naive delay-free on Can; 4,000 at 5e-4 is level, and
    # batch 128 matches batch 256 at every delay for half the cost (docs/results/robomimic.md, "The pathway's recipe")
    pathway=Recipe(steps=4000, batch_size=128, lr=5e-4, weight_decay=1e-3, warmup_steps=500, lr_schedule="cosine",
                   ema=True),
    ablation=_LEARNED_ABLATION,
    # robosuite's quaternions have w >= 0, so the nut's (w near 0) flips sign between steps: Square's base
    # fits its demonstrations only sign-free (docs/results/robomimic.md, "Square's base")
    quaternion_features=True,
    # 10,000 steps' cosine leaves Square's absolute-action base at 0.42 of 50, where steps 11,000 and 12,000 of
    # 30,000 reach 0.94 (docs/results/robomimic.md, "Square with absolute actions"); Transport's has 2.2 times
    # Square's samples and reaches 0.64 only at step 20,000 of 30,000 ("Transport with absolute actions")
    base_steps=(("robomimic/square_abs", 30_000), ("robomimic/transport_abs", 30_000)),
    demos=DemoSource(root="data/robomimic", suffix=".hdf5", episodes=200, expert_workers=None, replay_workers=2),
    sweep=Sweep(episodes=50, num_envs=5, workers=2, export_to="pretrained",
                base_bar=(("robomimic/can", 0.8), ("robomimic/square", 0.8), ("robomimic/transport", 0.6),
                          ("robomimic/can_abs", 0.8), ("robomimic/square_abs", 0.8), ("robomimic/transport_abs", 0.6))),
)
GYM = TaskProfile(
    family="gym", horizon=8, execute=4, max_delay=4, delays=(0, 1, 2, 3, 4), action_noise=0.3, noise_scale=1.0,
    base_policy="flow", base=_FLOW_BASE, pathway=KINETIX.pathway,
    ablation=(("Naive", "naive"), ("+ response-aligned target", "response-blind"),
              ("+ pending-action sequence", "pending-aware")),
)

PROFILES: dict[str, TaskProfile] = {p.family: p for p in (KINETIX, ROBOMIMIC, GYM)}


def profile(task: str) -> TaskProfile:
    """The profile of ``task``'s family (``"kinetix/cartpole_thrust"`` -> :data:`KINETIX`)."""
    family = task.partition("/")[0]
    if family not in PROFILES:
        raise ValueError(f"no task family {family!r} in task {task!r}; families: {', '.join(PROFILES)}")
    return PROFILES[family]


def profile_field(task: str, name: str) -> object:
    """A field of ``task``'s profile by its dotted name (``"base.lr"``, ``"sweep.episodes"``);
    the per-task fields are the task's own value: ``"sweep.base_bar"`` its bar (None where it has
    none), ``"base_size"`` its base's size, ``"base.steps"`` its base's optimizer steps,
    ``"demonstrator"`` whose episodes its bases clone."""
    value: object = profile(task)
    parts = name.split(".")
    for depth, part in enumerate(parts):
        if value is None:
            raise ValueError(f"the {profile(task).family} profile has no {'.'.join(parts[:depth])} settings")
        if part not in {f.name for f in fields(value)}:
            raise ValueError(f"no profile field {name!r}; fields: {', '.join(field_names())}")
        value = getattr(value, part)
    per_task = {"sweep.base_bar": lambda p: p.sweep.base_bar_for(task), "base_size": lambda p: p.base_size_for(task),
                "base.steps": lambda p: p.base_steps_for(task), "demonstrator": lambda p: p.demonstrator_for(task)}
    return per_task[name](profile(task)) if name in per_task else value


def field_names(value: object = KINETIX, prefix: str = "") -> list[str]:
    """Every dotted field name of a profile (``family``, ..., ``base.lr``, ..., ``sweep.base_bar``)."""
    names = []
    for f in fields(value):
        inner = getattr(value, f.name)
        names += field_names(inner, f"{prefix}{f.name}.") if hasattr(inner, "__dataclass_fields__") \
            else [prefix + f.name]
    return names
