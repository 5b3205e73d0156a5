"""The MPPI trajectory cost of a level, accumulated step by step over K sampled rollouts.

Example:
    >>> import numpy as np
    >>> from rapac_rl.envs.kinetix import SceneBatch
    >>> from rapac_rl.experts.config import CostConfig
    >>> sim = SceneBatch("cartpole_thrust", num_envs=3)
    >>> cost = RolloutCost(sim.plan, CostConfig(), horizon=4)
    >>> cost.start(3)
    >>> for t in range(4):
    ...     cost.add(t, sim.get_state(), sim.step(np.zeros((3, 6))))
    >>> cost.total.shape, bool((cost.total > 0).all())
    ((3,), True)
"""

from __future__ import annotations

import numpy as np

from rapac_rl.envs.kinetix.batch import dynamic_shape_kinematics
from rapac_rl.envs.kinetix.builder import ScenePlan
from rapac_rl.envs.kinetix.scene import Role

from .config import CostConfig


class RolloutCost:
    """Running cost of K rollouts; a rollout stops paying once it touched red or blue.

    Args:
        plan: the level's plan (which bodies are green and blue).
        weights: the cost terms.
        horizon: number of steps a rollout lasts (for the red penalty's remaining steps).
    """

    def __init__(self, plan: ScenePlan, weights: CostConfig, horizon: int) -> None:
        self.plan = plan
        self.weights = weights
        self.horizon = horizon
        dynamic = list(plan.dynamic_shapes)
        green = plan.scene.role_indices(Role.GREEN)[0]
        blue = plan.scene.role_indices(Role.BLUE)[0]
        self._green = dynamic.index(green)
        self._blue = dynamic.index(blue) if blue in dynamic else None
        offset = plan.shape_offset[blue]
        self._blue_fixed = complex(offset[0], offset[1])
        self._via = None if weights.via is None else complex(*weights.via)
        self.total = np.zeros(0)
        self.ended = np.zeros(0, dtype=bool)
        self.succeeded = np.zeros(0, dtype=bool)

    def start(self, samples: int) -> None:
        """Clears the accumulators for ``samples`` rollouts."""
        self.total = np.zeros(samples)
        self.ended = np.zeros(samples, dtype=bool)
        self.succeeded = np.zeros(samples, dtype=bool)

    def add(self, t: int, state: np.ndarray, reward: np.ndarray) -> None:
        """Adds step ``t``'s cost from the state after the step [K, D, 6] and its reward [K]."""
        w = self.weights
        position, velocity, heading, _ = dynamic_shape_kinematics(self.plan, state)
        green = position[:, self._green]
        blue = self._blue_fixed if self._blue is None else position[:, self._blue]
        distance = np.abs(green - blue)
        route = distance if self._via is None else self.route(green, blue)
        step = w.distance * route
        if w.tilt:
            step = step + w.tilt * (1.0 - heading[:, self._green].real)
        if w.goal_speed:
            speed2 = np.abs(velocity[:, self._green]) ** 2
            step = step + w.goal_speed * speed2 * np.exp(-distance / w.goal_radius)
        if w.terminal and t == self.horizon - 1:
            step = step + w.terminal * distance
        live = ~self.ended
        red = live & (reward < 0)
        blue_hit = live & (reward > 0)
        remaining = self.horizon - 1 - t
        step = np.where(red, w.red + w.distance * route * remaining, step)
        step = np.where(blue_hit, -w.success, step)
        self.total += np.where(live, step, 0.0)
        self.succeeded |= blue_hit
        self.ended |= red | blue_hit

    def route(self, green: np.ndarray, blue: np.ndarray | complex) -> np.ndarray:
        """Green-blue distance [K] via ``weights.via`` for green not yet past its x."""
        via = self._via
        before = (via.real - green.real) * (np.real(blue) - via.real) > 0
        detour = np.abs(green - via) + np.abs(via - blue)
        return np.where(before, detour, np.abs(green - blue))


__all__ = ["RolloutCost"]
