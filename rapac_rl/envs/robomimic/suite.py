"""Builds the robosuite environment of a task with the project's fixed settings.

Example:
    >>> from rapac_rl.envs.robomimic.suite import make_suite_env
    >>> env, env_args = make_suite_env("can", seed=0)
    >>> env_args["env_name"], env.control_freq
    ('PickPlaceCan', 20)
"""

from __future__ import annotations

import copy
import logging
from typing import Any

import robosuite
from robosuite.controllers import load_composite_controller_config

from .tasks import TASK_SPECS

logging.getLogger("robosuite_logs").setLevel(logging.ERROR)

ROBOSUITE_ENV_TYPE = 1  # robomimic's EnvType.ROBOSUITE_TYPE, stored in env_args


def controller_config(world_frame: bool, absolute: bool = False) -> dict[str, Any]:
    """robosuite 1.5's BASIC composite controller for Panda (OSC_POSE arms, delta inputs).

    With ``world_frame`` every arm reads its input in the world frame instead of its base
    frame (``input_ref_frame="world"``), the convention of robomimic's Transport data; with
    ``absolute`` it reads the pose to reach instead of a step (``input_type="absolute"``).
    """
    config = copy.deepcopy(load_composite_controller_config(controller="BASIC", robot="Panda"))
    for part in config["body_parts"].values():
        if part.get("type") == "OSC_POSE":
            if world_frame:
                part["input_ref_frame"] = "world"
            if absolute:
                part["input_type"] = "absolute"
    return config


def suite_kwargs(task: str, **overrides: Any) -> dict[str, Any]:
    """The keyword arguments of ``robosuite.make`` for ``task`` (JSON-serialisable)."""
    spec = TASK_SPECS[task]
    kwargs: dict[str, Any] = dict(
        robots=list(spec.robots),
        controller_configs=controller_config(spec.world_frame, spec.absolute),
        has_renderer=False,
        has_offscreen_renderer=False,
        use_camera_obs=False,
        use_object_obs=True,
        reward_shaping=False,
        control_freq=20,
        horizon=spec.horizon,
        ignore_done=True,
        hard_reset=False,
    )
    kwargs.update(overrides)
    return kwargs


def make_suite_env(task: str, seed: int | None = None, **overrides: Any):
    """Returns ``(robosuite env, env_args)``; ``env_args`` is robomimic's env metadata.

    ``seed`` seeds robosuite's generator (object placements and, for Transport, the
    hammer's sampled geometry, fixed at construction since ``hard_reset`` is off).
    """
    if task not in TASK_SPECS:
        raise ValueError(f"unknown RoboMimic task {task!r}; expected one of {tuple(TASK_SPECS)}")
    kwargs = suite_kwargs(task, **overrides)
    env = robosuite.make(TASK_SPECS[task].env_name, seed=seed, **kwargs)
    env_args = dict(env_name=TASK_SPECS[task].env_name, type=ROBOSUITE_ENV_TYPE,
                    env_version=robosuite.__version__, env_kwargs=kwargs)
    return env, env_args
