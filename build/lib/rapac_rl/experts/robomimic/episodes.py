"""Runs a scripted expert for one episode and keeps the rollout.

Example:
    >>> from rapac_rl.envs.robomimic import RobomimicEnv
    >>> from rapac_rl.experts.robomimic import make_expert
    >>> env = RobomimicEnv("can", terminate_on_success=False, return_state=True)
    >>> ep = run_episode(env, make_expert(env), seed=0)
    >>> ep.success, ep.rollout["action"].shape[-1]
    (True, 7)
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict
from torchrl.envs.utils import step_mdp

from .machine import StageMachine


@dataclass
class Episode:
    """One expert episode: ``rollout`` is a torchrl rollout ``[T]`` (root + ``"next"``).

    ``success``: the expert finished its script (object released) with the task's check
    true, within the horizon. ``stages`` lists the stages in the order they were entered
    (per arm for Transport), ``final_stage`` is the stage the episode ended in.
    """

    rollout: TensorDict
    success: bool
    stages: list[str]
    final_stage: str

    @property
    def length(self) -> int:
        return int(self.rollout.shape[0])


def run_episode(env, expert: StageMachine, seed: int | None = None,
                max_steps: int | None = None) -> Episode:
    """Resets ``env`` (seeded with ``seed`` when given) and runs ``expert`` until it is done.

    Build ``env`` with ``terminate_on_success=False``: the script decides when a demo is
    complete (Square's check fires while the gripper still holds the nut).
    """
    if seed is not None:
        env.set_seed(seed)
    td = env.reset()
    expert.reset()
    steps = []
    for _ in range(max_steps or env.horizon):
        td["action"] = torch.as_tensor(expert.act(), dtype=torch.float32)
        td = env.step(td)
        steps.append(td)
        if expert.done or bool(td["next", "done"]):
            break
        td = step_mdp(td, keep_other=True)
    success = expert.done and env.success()
    return Episode(torch.stack(steps), success, list(expert.visited), expert.stage)
