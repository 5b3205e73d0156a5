"""gym/Pendulum-v1's scripted methods: a model-based planner (no learning, no checkpoint).

- ``naive``: pending-blind, request-aligned (Naive async);
- ``pending-aware``: plans from the state the pending actions lead to, response-aligned;
- ``response-blind``: pending-blind, response-aligned.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from rapac_rl.methods.registry import Method, MethodContext, register

if TYPE_CHECKING:
    from rapac_rl.policies.scripted import PendulumChunkPlanner

PENDULUM = ("gym/Pendulum-v1",)


def _planner(pending_aware: bool):
    def load(ctx: MethodContext, path: Path | None) -> PendulumChunkPlanner:
        from rapac_rl.policies.scripted import PendulumChunkPlanner

        return PendulumChunkPlanner(ctx.horizon, pending_aware=pending_aware)

    return load


NAIVE = register(Method(
    name="naive", label="Naive", description="scripted planner, pending-blind, request-aligned (Naive async)",
    alignment="request", tasks=PENDULUM, load=_planner(False)))
PENDING_AWARE = register(Method(
    name="pending-aware", label="Pending-aware",
    description="scripted planner rolled through the pending actions, response-aligned",
    alignment="response", tasks=PENDULUM, load=_planner(True)))
RESPONSE_BLIND = register(Method(
    name="response-blind", label="Response-blind", description="scripted planner, pending-blind, response-aligned",
    alignment="response", tasks=PENDULUM, load=_planner(False)))
