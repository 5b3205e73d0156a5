"""A delay-free MPPI expert that plans on K copies of a Kinetix level's simulator.

At every planning call the real env's physical state is written into a
:class:`~rapac_rl.envs.kinetix.SceneBatch` of K sample copies, K perturbations of a
warm-started nominal plan are rolled out, and the nominal becomes their softmin-weighted
average (MPPI). The real env is only read, never stepped or written.

Example:
    >>> from rapac_rl.envs.kinetix import make_kinetix_env
    >>> from rapac_rl.experts import MPPIExpert
    >>> env = make_kinetix_env("cartpole_thrust", num_envs=2, seed=0)
    >>> td = env.reset()
    >>> expert = MPPIExpert(env, seed=0)
    >>> expert.act(0).shape                  # the action for copy 0 now
    (6,)
    >>> expert.plan(1, shift=0).shape        # a whole chunk for copy 1
    (32, 6)
"""

from __future__ import annotations

import numpy as np

from rapac_rl.envs.kinetix import KinetixEnv, SceneBatch
from rapac_rl.envs.kinetix.env import ACTION_DIM, execute_action

from .config import ExpertConfig, expert_config
from .cost import RolloutCost


class MPPIExpert:
    """MPPI on simulator copies, one warm-started nominal plan per copy of ``env``.

    Args:
        env: the real env (read through ``get_physics_state``).
        config: planner and cost settings; the level's defaults if omitted.
        seed: seeds the sampling noise.
    """

    def __init__(self, env: KinetixEnv, config: ExpertConfig | None = None,
                 seed: int | None = None) -> None:
        self.env = env
        self.config = config or expert_config(env.level)
        p = self.config.planner
        self.sim = SceneBatch(env.sim.plan, p.samples)
        self.cost = RolloutCost(self.sim.plan, self.config.cost, p.horizon)
        scene = self.sim.scene
        self.motor_entries = list(scene.motor_bindings)
        self.thrust_entries = [4 + b for b in scene.thruster_bindings]
        self.entries = np.asarray(self.motor_entries + self.thrust_entries, dtype=np.int64)
        self._low = np.asarray([-1.0] * len(self.motor_entries) + [0.0] * len(self.thrust_entries))
        self._knots = -(-p.horizon // p.hold)
        self.rng = np.random.default_rng(seed)
        # from_state: one fixed draw for every plan, so that a plan depends on the state alone
        self._common_noise = (np.random.default_rng(0).normal(0.0, p.sigma, (p.iterations, p.samples, self._knots,
                                                                             len(self.entries)))
                              if p.from_state else None)
        self._nominal = np.zeros((env.batch_size[0], p.horizon, len(self.entries)))
        self._started = np.zeros(env.batch_size[0], dtype=bool)
        self.reset()

    @property
    def horizon(self) -> int:
        """The length of the chunks :meth:`plan` returns."""
        return self.config.planner.horizon

    def reset(self, env_index: int | None = None) -> None:
        """Forgets the nominal plan of one copy (all by default), e.g. after a reset.

        Resetting all copies also rebuilds the sample copies, so that no contact
        warm-starting carries over and an episode's plans depend only on its own history.
        """
        index = slice(None) if env_index is None else env_index
        if env_index is None:
            self.sim.reset()
        self._nominal[index] = np.asarray(self.config.planner.initial_action)[self.entries]
        self._started[index] = False

    def warm_start(self, env_index: int = 0) -> np.ndarray:
        """A copy of copy ``env_index``'s nominal plan [horizon, planned entries]: the next plan's warm start."""
        return self._nominal[env_index].copy()

    def set_warm_start(self, env_index: int, nominal: np.ndarray) -> None:
        """Makes ``nominal`` (as :meth:`warm_start` returns it) copy ``env_index``'s warm start."""
        if nominal.shape != self._nominal.shape[1:]:
            raise ValueError(f"a warm start of shape {self._nominal.shape[1:]} is needed, got {nominal.shape}")
        self._nominal[env_index] = nominal
        self._started[env_index] = True

    def act(self, env_index: int = 0) -> np.ndarray:
        """Plans from copy ``env_index``'s current state and returns its next action [6]."""
        shift = 1 if self._started[env_index] else 0
        return self.plan(env_index, shift=shift)[0]

    def plan(self, env_index: int = 0, shift: int = 0, state: np.ndarray | None = None,
             committed: np.ndarray | None = None) -> np.ndarray:
        """Re-plans copy ``env_index`` and returns the chunk [horizon, 6] starting now.

        Args:
            env_index: which copy of the real env.
            shift: control steps since the last plan of this copy (the warm start drops
                that many entries of the previous nominal and repeats its last one).
            state: plan from this physical state [D, 6] instead of the copy's current one
                (e.g. a stale observation).
            committed: actions [c, 6] that will run first whatever the plan says; the
                sampled rollouts use them for their first c steps.
        """
        p = self.config.planner
        nominal = self._nominal[env_index]
        if p.from_state:
            nominal = np.broadcast_to(np.asarray(p.initial_action)[self.entries], nominal.shape)
        elif shift:
            nominal = np.concatenate([nominal[shift:], np.repeat(nominal[-1:], shift, axis=0)])
        if committed is not None and len(committed):
            nominal = nominal.copy()
            nominal[:len(committed)] = committed[:, self.entries]
        fixed = 0 if committed is None else len(committed)
        if state is None:
            state = self.env.get_physics_state([env_index])[0]
        for i in range(p.iterations):
            nominal = self._improve(state, nominal, fixed, None if self._common_noise is None else self._common_noise[i])
        self._nominal[env_index] = nominal
        self._started[env_index] = True
        chunk = np.zeros((p.horizon, ACTION_DIM))
        chunk[:, self.entries] = nominal
        return chunk

    def _improve(self, state: np.ndarray, nominal: np.ndarray, fixed: int,
                 knot_noise: np.ndarray | None = None) -> np.ndarray:
        """One MPPI update of ``nominal`` [H, A] from ``state`` [D, 6], with ``knot_noise`` [K, knots, A]
        or a fresh draw."""
        p = self.config.planner
        k, h = p.samples, p.horizon
        if knot_noise is None:
            knot_noise = self.rng.normal(0.0, p.sigma, size=(k, self._knots, len(self.entries)))
        noise = np.repeat(knot_noise, p.hold, axis=1)[:, :h]
        noise[0] = 0.0  # sample 0 re-evaluates the nominal itself
        noise[:, :fixed] = 0.0
        actions = np.clip(nominal[None] + noise, self._low, 1.0)
        costs = self._rollout(state, actions)
        best = costs.min()
        scale = p.temperature * max(np.median(costs) - best, 1e-6)
        weights = np.exp(-(costs - best) / scale)
        weights /= weights.sum()
        return np.einsum("k,kha->ha", weights, actions)

    def _rollout(self, state: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Cost [K] of each action sequence [K, H, A] from ``state``."""
        k, h = actions.shape[:2]
        self.sim.set_state(np.broadcast_to(state, (k, *state.shape)))
        self.cost.start(k)
        full = np.zeros((k, ACTION_DIM))
        for t in range(h):
            full[:, self.entries] = actions[:, t]
            reward = self.sim.step(execute_action(full))
            self.cost.add(t, self.sim.get_state(), reward)
            if self.cost.ended.all():
                break
        return self.cost.total


__all__ = ["MPPIExpert"]
