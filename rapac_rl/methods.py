"""The methods ``python -m rapac_rl.eval`` can compare, per task family.

A method is a chunk actor and the alignment its chunks need. Until the learned policies
land (issue [3]), the only task family with methods is ``gym/Pendulum-v1``, with a
scripted model-based planner: it shows what the executor does, not what RAPAC-DP learns.
"""

from __future__ import annotations

from dataclasses import dataclass

from tensordict.nn import TensorDictModuleBase


@dataclass(frozen=True)
class Method:
    name: str
    alignment: str
    description: str
    checkpoint: str | None = None

    def actor(self, horizon: int) -> TensorDictModuleBase:
        from rapac_rl.policies import ChunkActor
        from rapac_rl.policies.scripted import PendulumChunkPlanner

        return ChunkActor(PendulumChunkPlanner(horizon, pending_aware=self.name == "pending-aware"))


PENDULUM_METHODS = {
    m.name: m
    for m in (
        Method("naive", "request", "scripted planner, pending-blind, request-aligned (Naive async)"),
        Method("pending-aware", "response", "scripted planner rolled through the pending actions, response-aligned"),
        Method("response-blind", "response", "scripted planner, pending-blind, response-aligned"),
    )
}


PENDULUM_ABLATION = [
    ("Naive", "naive"),
    ("+ response-aligned target", "response-blind"),
    ("+ pending-action sequence", "pending-aware"),
]


def ablation_rows(task: str) -> list[tuple[str, str]]:
    """The cumulative rows of the paper's Table I available on ``task``: (label, method)."""
    methods_for(task)
    return PENDULUM_ABLATION


def methods_for(task: str) -> dict[str, Method]:
    """The methods available on ``task``."""
    if task == "gym/Pendulum-v1":
        return PENDULUM_METHODS
    raise ValueError(
        f"no evaluation methods for task {task!r} yet; available: gym/Pendulum-v1 "
        "(learned policies for kinetix/* and robomimic/* come with issues [3] and [4])"
    )
