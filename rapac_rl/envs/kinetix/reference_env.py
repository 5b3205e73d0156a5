"""The original Kinetix as a torchrl env with the port's interface, for running the port's policies in it.

:class:`ReferenceKinetixEnv` is a :class:`~.env.KinetixEnv` whose control step runs in
the original Kinetix (:class:`~.reference.ReferenceKinetix`, a subprocess of the
reference venv) instead of pymunk: the same specs, action noise and clipping, and the
port's observation (:mod:`~.observation`) computed from the reference's body states, so
that a policy trained on the port runs unchanged, e.g. inside a
:class:`~rapac_rl.transforms.DelayedActionChunk`. The episode ends as Kinetix decides.

Example:
    >>> from rapac_rl.envs.kinetix.reference import reference_available
    >>> if reference_available():
    ...     env = ReferenceKinetixEnv("cartpole_thrust", num_envs=2, seed=0)
    ...     assert env.rollout(3)["next", "observation"].shape == (2, 3, 108)
    ...     env.close()
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .batch import STATE_FIELDS
from .builder import ScenePlan
from .env import KinetixEnv
from .reference import ReferenceKinetix


def rigid_state(plan: ScenePlan, shapes: dict[str, np.ndarray]) -> np.ndarray:
    """The port's physical state [N, D, 6] (see :data:`~.batch.STATE_FIELDS`) from Kinetix's
    per-shape state (``position``, ``rotation``, ``velocity``, ``angular_velocity``, [N, S, ...]).

    A rigid body that merges welded shapes gets their centre of mass and its velocity, its
    first shape's rotation (the plan's frame), and the spin that carries their angular
    momentum about the centre of mass (jax2d's weld is soft: the welded shapes' own spins
    differ a little).
    """
    bodies = plan.scene.bodies
    n = shapes["position"].shape[0]
    state = np.zeros((n, plan.num_dynamic, len(STATE_FIELDS)))
    for k, members in enumerate(plan.dynamic_members):
        idx = list(members)
        m = np.asarray([bodies[i].mass for i in idx])
        inertia = np.asarray([bodies[i].inertia for i in idx])
        centre = np.einsum("s,nsc->nc", m, shapes["position"][:, idx]) / m.sum()
        velocity = np.einsum("s,nsc->nc", m, shapes["velocity"][:, idx]) / m.sum()
        arm = shapes["position"][:, idx] - centre[:, None]
        rel = shapes["velocity"][:, idx] - velocity[:, None]
        momentum = inertia * shapes["angular_velocity"][:, idx] + m * (arm[..., 0] * rel[..., 1] - arm[..., 1] * rel[..., 0])
        state[:, k, 0:2], state[:, k, 3:5] = centre, velocity
        state[:, k, 2] = shapes["rotation"][:, idx[0]]
        state[:, k, 5] = momentum.sum(axis=1) / plan.dynamic_moment[k]
    return state


class ReferenceKinetixEnv(KinetixEnv):
    """``num_envs`` copies of a level in the original Kinetix, with :class:`~.env.KinetixEnv`'s interface.

    Args:
        level: one of :data:`rapac_rl.envs.kinetix.LEVELS`.
        num_envs: copies (the batch size), stepped together in the reference worker.
        python: the reference venv's python (default: :func:`~.reference.reference_python`).
        **kwargs: as :class:`~.env.KinetixEnv` (``action_noise``, ``max_steps``, ``seed``, ...).

    The observation, reward and ends come from the reference (its sparse reward: -1 red,
    +1 blue, 0); ``get_physics_state``, ``set_physics_state`` and ``render`` still show the
    unused pymunk copies. Call ``close()`` to stop the worker.
    """

    def __init__(self, level: str, num_envs: int = 1, *, python: str | Path | None = None, **kwargs) -> None:
        super().__init__(level, num_envs, **kwargs)
        self._python = python
        self._reference: ReferenceKinetix | None = None
        self._state = np.repeat(self.sim.get_state()[:1], num_envs, axis=0)

    @property
    def reference(self) -> ReferenceKinetix:
        """The worker, started on first use (a collector's probe env that never steps starts none)."""
        if self._reference is None:
            self._reference = ReferenceKinetix(self.level, self.batch_size[0], python=self._python)
        return self._reference

    def _restart(self, env_ids: np.ndarray) -> None:
        self._state = rigid_state(self.sim.plan, self.reference.reset(env_ids))

    def _advance(self, action: np.ndarray) -> np.ndarray:
        out = self.reference.step(action)
        self._state = rigid_state(self.sim.plan, out)
        return out["reward"]

    def _physical_state(self) -> np.ndarray:
        return self._state

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Stops the reference worker, then closes the env."""
        if self._reference is not None:
            self._reference.close()
            self._reference = None
        super().close(raise_if_closed=raise_if_closed)


__all__ = ["ReferenceKinetixEnv", "rigid_state"]
