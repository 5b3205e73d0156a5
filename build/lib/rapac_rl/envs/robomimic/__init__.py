"""RoboMimic's Can, Square and Transport on robosuite 1.5 as torchrl envs.

``rapac_rl.envs.make_env("robomimic/<task>")`` calls :func:`make_robomimic_env`. One copy
is a :class:`RobomimicEnv`; several copies run in worker processes (torchrl
``ParallelEnv``, one robosuite sim per process) or, with ``parallel=False``, in this
process one after the other (``SerialEnv``). robosuite and MuJoCo are the optional extra
``[robomimic]``. See ``docs/robomimic.md``.

Example:
    >>> from rapac_rl.envs import make_env
    >>> env = make_env("robomimic/square", num_envs=2, seed=0, parallel=False)
    >>> td = env.rand_step(env.reset())
    >>> td["observation"].shape, td["next", "success"].shape
    (torch.Size([2, 23]), torch.Size([2, 1]))
"""

from __future__ import annotations

import functools
import importlib
from typing import TYPE_CHECKING, Any

from rapac_rl.extras import extra_required

from .tasks import TASK_SPECS, TASKS, TaskSpec

if TYPE_CHECKING:
    from torchrl.envs import EnvBase

    from .env import RobomimicEnv


def __getattr__(name: str):
    """Imports robosuite only when an env is built (keeps the CLIs' ``--help`` fast)."""
    if name != "RobomimicEnv":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    with extra_required("robomimic"):
        return importlib.import_module(".env", __name__).RobomimicEnv


def make_robomimic_env(task: str, num_envs: int = 1, seed: int | None = None,
                       parallel: bool | None = None, action_noise: float = 0.0, **kwargs: Any) -> EnvBase:
    """Builds ``task`` with ``num_envs`` copies.

    Args:
        task: "can", "square" or "transport".
        num_envs: copies; 1 gives a :class:`RobomimicEnv` with batch size ``[]``, more a
            batched env with batch size ``[num_envs]``.
        seed: seeds each copy's robosuite generator at construction and then the env
            (``set_seed(seed)``: copy ``i`` of a batched env gets ``seed + i``).
        parallel: run copies in worker processes (default when ``num_envs > 1``);
            ``False`` steps them serially in this process.
        action_noise: std of Gaussian noise on every executed action
            (:class:`~rapac_rl.transforms.ActionNoise` around the env; none at 0).
        **kwargs: :class:`RobomimicEnv` arguments (``horizon``, ``terminate_on_success``,
            ``return_state``, robosuite overrides).
    """
    from torchrl.envs import ParallelEnv, SerialEnv, TransformedEnv

    from rapac_rl.transforms import ActionNoise

    if task not in TASK_SPECS:
        raise ValueError(f"unknown RoboMimic task {task!r}; expected one of {TASKS}")
    with extra_required("robomimic"):
        from .env import RobomimicEnv

    if num_envs == 1:
        env: EnvBase = RobomimicEnv(task, seed=seed, **kwargs)
    else:
        create = functools.partial(RobomimicEnv, task, seed=seed, **kwargs)
        batched = ParallelEnv if parallel is None or parallel else SerialEnv
        env = batched(num_envs, create)
    if action_noise > 0:
        env = TransformedEnv(env, ActionNoise(action_noise))
    if seed is not None:
        env.set_seed(seed)
    return env


__all__ = ["TASKS", "TASK_SPECS", "TaskSpec", "RobomimicEnv", "make_robomimic_env"]
