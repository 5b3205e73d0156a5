"""The entity-feature observation: one row of features per scene body, flattened.

Every body of the level (walls and floor included, in scene order) contributes
:data:`FEATURES`: its world pose and velocity (``x, y, cos, sin, vx, vy, w``; zero velocity
for static bodies), a static flag and a one-hot of its role. Values are clipped to
[-10, 10] as in Kinetix's symbolic observation. Like Kinetix, it has no time step and no
joint angles: the dynamics enter through the bodies' poses and velocities.

Example:
    >>> from rapac_rl.envs.kinetix.batch import SceneBatch
    >>> sim = SceneBatch("cartpole_thrust", num_envs=2)
    >>> obs = EntityObservation(sim.plan)
    >>> obs(sim.get_state()).shape   # 9 bodies x 12 features
    (2, 108)
"""

from __future__ import annotations

import numpy as np

from .batch import dynamic_shape_kinematics
from .builder import ScenePlan
from .scene import Role

FEATURES = ("x", "y", "cos", "sin", "vx", "vy", "w", "static",
            "neutral", "green", "blue", "red")
CLIP = 10.0


class EntityObservation:
    """Maps physical states [N, D, 6] to observations [N, num_bodies * 12] (float32)."""

    def __init__(self, plan: ScenePlan) -> None:
        self.plan = plan
        bodies = plan.scene.bodies
        self.num_bodies = len(bodies)
        self.size = self.num_bodies * len(FEATURES)
        # what never changes: static poses, zero velocities, flags and roles
        template = np.zeros((self.num_bodies, len(FEATURES)), dtype=np.float32)
        template[:, 0:2] = plan.shape_offset
        template[:, 2] = np.cos(plan.shape_angle)
        template[:, 3] = np.sin(plan.shape_angle)
        for i, b in enumerate(bodies):
            template[i, 7] = b.static
            template[i, 8 + Role(b.role)] = 1.0
        self._template = np.clip(template, -CLIP, CLIP)[None]

    @property
    def names(self) -> list[str]:
        """``"<body>.<feature>"`` for every observation entry, in order."""
        return [f"{i}.{f}" for i in range(self.num_bodies) for f in FEATURES]

    def __call__(self, state: np.ndarray) -> np.ndarray:
        position, velocity, heading, w = dynamic_shape_kinematics(self.plan, state)
        moving = np.stack([position.real, position.imag, heading.real, heading.imag,
                           velocity.real, velocity.imag, w], axis=-1)
        out = np.repeat(self._template, state.shape[0], axis=0)
        out[:, self.plan.dynamic_shapes, :7] = np.clip(moving, -CLIP, CLIP)
        return out.reshape(state.shape[0], self.size)
