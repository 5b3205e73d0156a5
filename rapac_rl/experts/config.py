"""Settings of the MPPI expert: the planner's budget and the cost terms of one level.

Example:
    >>> from rapac_rl.experts.config import expert_config
    >>> cfg = expert_config("h17_unicycle")
    >>> cfg.cost.tilt > 0, cfg.planner.samples
    (True, 64)
    >>> expert_config("cartpole_thrust", samples=16).planner.samples
    16
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace


@dataclass(frozen=True)
class PlannerConfig:
    """Budget and sampling of MPPI (model-predictive path integral control).

    Attributes:
        samples: K action sequences rolled out per iteration (sample 0 is the nominal).
        horizon: planned control steps.
        hold: control steps each sampled knot is held (noise is drawn per knot).
        iterations: MPPI updates per planning call.
        sigma: std of the knot noise, in action units.
        temperature: softmin temperature as a fraction of (median - min) cost.
        initial_action: the nominal action [6] before the first plan (e.g. hover thrust,
            or a gripper closed on the green body).
        from_state: every plan starts from ``initial_action`` instead of the previous plan and
            draws the same noise, so the planned action is a deterministic function of the state
            alone, as a base's is (its demonstrations' labels then carry no sampling noise and no
            history). Left out of :meth:`ExpertConfig.to_dict` when off, so that the configs
            recorded before it existed stay equal.
    """

    samples: int = 64
    horizon: int = 32
    hold: int = 2
    iterations: int = 2
    sigma: float = 0.5
    temperature: float = 0.1
    initial_action: tuple[float, ...] = (0.0,) * 6
    from_state: bool = False


@dataclass(frozen=True)
class CostConfig:
    """Weights of the trajectory cost (lower is better), summed over the horizon.

    Attributes:
        distance: per step, times the green-blue centre distance (m).
        red: paid once when green touches red, plus ``distance`` times the distance for
            every remaining horizon step (a failed sample never gets closer).
        success: bonus (subtracted) when green touches blue; later steps cost nothing.
        tilt: per step, times ``1 - cos(angle)`` of the green body (keep it upright).
        goal_speed: per step, times the green speed squared, weighted by
            ``exp(-distance / goal_radius)`` (arrive slowly, e.g. on a landing pad).
        goal_radius: length scale (m) of the ``goal_speed`` weighting.
        terminal: times the distance at the last horizon step.
        via: a world point (x, y) the green body must pass on its way, e.g. above a
            wall: while green is still on the far side of ``via``'s x from blue, the
            distance is measured along the detour green -> via -> blue (and the red
            penalty uses it too). ``None`` (the default) measures the straight distance;
            it is left out of :meth:`ExpertConfig.to_dict`, so the configs recorded
            before this term existed stay equal.
    """

    distance: float = 1.0
    red: float = 100.0
    success: float = 100.0
    tilt: float = 0.0
    goal_speed: float = 0.0
    goal_radius: float = 0.5
    terminal: float = 0.0
    via: tuple[float, float] | None = None


@dataclass(frozen=True)
class ExpertConfig:
    """Everything that defines the expert of one level."""

    planner: PlannerConfig = field(default_factory=PlannerConfig)
    cost: CostConfig = field(default_factory=CostConfig)

    def to_dict(self) -> dict:
        """Plain JSON data (lists, not tuples), equal to itself after a JSON round trip.

        Optional cost terms that are off (``None``) and ``from_state`` when off are left out.
        """
        data = json.loads(json.dumps(asdict(self)))
        data["cost"] = {k: v for k, v in data["cost"].items() if v is not None}
        if not self.planner.from_state:
            del data["planner"]["from_state"]
        return data


# per-level departures from the defaults; tuned on this machine (see docs/kinetix_experts.md)
_HOVER = (0.0, 0.0, 0.0, 0.0, 0.5, 0.5)
LEVEL_CONFIGS: dict[str, ExpertConfig] = {
    # both finger pairs closed on the block from the start (entry 0 = +1, entry 3 = -1),
    # gentler samples: the block falls onto red within 16-24 steps unless gripped at once
    "grasp_easy": ExpertConfig(PlannerConfig(sigma=0.3, temperature=0.02,
                                             initial_action=(1.0, 0.0, 0.0, -1.0, 0.0, 0.0))),
    # a medium throw (entry 0 = 0.375) to start from, seen to its end at horizon 64
    "catapult": ExpertConfig(PlannerConfig(horizon=64, sigma=0.25, temperature=0.02,
                                           initial_action=(0.375, 0.0, 0.0, 0.0, 0.0, 0.0))),
    "cartpole_thrust": ExpertConfig(PlannerConfig(initial_action=_HOVER)),
    "hard_lunar_lander": ExpertConfig(PlannerConfig(initial_action=_HOVER),
                                      CostConfig(goal_speed=2.0)),
    # the ball is routed over the wall (top 1.47 m at x 3.16), not pinned against it
    "chain_lander": ExpertConfig(PlannerConfig(sigma=0.3, initial_action=_HOVER),
                                 CostConfig(goal_speed=2.0, via=(3.16, 2.0))),
    # under Kinetix's gravity (-9.81) tilt 0.5 kept the body up but rarely reached the goal (0 of 47); 4.0: 30 of 30
    "h17_unicycle": ExpertConfig(cost=CostConfig(tilt=4.0)),
    # with its arm's motor at the reference's strength (port fix 8, 4.5 times weaker than before) 64
    # samples caught in 0.67 of 24 episodes, 256 in 0.92 (results/kinetix_experts_p6_catcher/)
    "catcher_v3": ExpertConfig(PlannerConfig(samples=256)),
    # 256 samples cut the label noise of the expert's action at a state by a third (0.200 -> 0.133 from its warm
    # start, 0.298 -> 0.200 cold; results/kinetix_label_spread/mjc_half_cheetah*.json): its 64-sample clones failed
    "mjc_half_cheetah": ExpertConfig(PlannerConfig(samples=256)),
    # the goal is reached on the second bounce, over 2 s after the first one
    "trampoline": ExpertConfig(PlannerConfig(horizon=96)),
}


def expert_config(level: str, **planner_overrides) -> ExpertConfig:
    """The level's expert settings, with optional :class:`PlannerConfig` fields replaced."""
    config = LEVEL_CONFIGS.get(level, ExpertConfig())
    if planner_overrides:
        config = replace(config, planner=replace(config.planner, **planner_overrides))
    return config


__all__ = ["PlannerConfig", "CostConfig", "ExpertConfig", "LEVEL_CONFIGS", "expert_config"]
