"""A probe of the port's motor law against the original Kinetix: the motors' relative spins, step by step.

Kinetix kicks each motor's joint once per physics step, outside its solver, by
``gain * tanh(0.1 e)`` (``e`` the relative spin's error), and the kick may overshoot the
target. The port's motor (:class:`rapac_rl.envs.kinetix.batch.SceneBatch`) is a chipmunk
``SimpleMotor`` capped at that impulse but stopping at the target. This probe runs a level
from its start state under one held action in three simulators side by side: the port, the
port with the motor driven to where Kinetix's kick would land (the same capped impulse,
allowed to overshoot, still inside chipmunk's solver) and the reference. It prints every
motor's relative spin ``w_b - w_a`` (rad/s) after each control step, and the largest
revolute-joint gap of the overshooting variant, the reason the port stops at the target.
With ``--drift``, it runs the fidelity comparison instead (``rapac_rl.envs.kinetix.fidelity``,
random and held sequences) on the port and on the variant, and prints their drift from the
reference side by side.

It is a probe, not the port: the overshooting law lives only here until measured on policies.
Needs the reference venv (``scripts/kinetix_reference_setup.sh``).

Example (from a shell):
    python scripts/kinetix_motor_law_probe.py car_launch --action 1,0,0,0,0,0 --steps 7
    python scripts/kinetix_motor_law_probe.py car_launch --drift --steps 50
"""

from __future__ import annotations

import sys

import numpy as np

from rapac_rl.arguments import ArgumentParser, fail, float_vector, positive_int
from rapac_rl.envs.kinetix.batch import SceneBatch, _MotorTable, pivot_gaps
from rapac_rl.envs.kinetix.builder import PHYSICS_DT


class _OvershootingTable(_MotorTable):
    """The port's motor law with the rate set to where Kinetix's capped kick lands, not to the target."""

    def __init__(self, plan) -> None:
        super().__init__(plan)
        moment = plan.dynamic_moment
        inverse = np.append(np.where(moment > 0, 1.0 / np.where(moment > 0, moment, 1.0), 0.0), 0.0)
        self.inverse_sum = inverse[self.a] + inverse[self.b]

    def drive(self, records: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        _, max_force = super().drive(records, action)
        w = np.concatenate([records[:, :, 5], np.zeros((records.shape[0], 1))], axis=1)
        spin = w[:, self.b] - w[:, self.a]
        error = spin - self.speed * action[:, self.binding]
        lands = spin - np.sign(error) * max_force * PHYSICS_DT * self.inverse_sum
        return -lands, max_force


class OvershootingMotors(SceneBatch):
    """The port with each motor driven to where Kinetix's kick lands, not to its target."""

    def __init__(self, level: str, num_envs: int = 1) -> None:
        super().__init__(level, num_envs)
        self._motors = _OvershootingTable(self.plan)


def relative_spins(plan, state: np.ndarray) -> np.ndarray:
    """``w_b - w_a`` of every motor, from physical states [N, D, 6] (copy 0)."""
    w = np.append(state[0, :, 5], 0.0)
    d = plan.num_dynamic
    return np.asarray([w[m.b if m.b >= 0 else d] - w[m.a if m.a >= 0 else d] for m in plan.motors])


def print_drift(level: str, steps: int) -> int:
    """The fidelity comparison's drift of the port and of the variant, at steps 5 and 25 (or ``steps``)."""
    from rapac_rl.envs.kinetix.fidelity import action_sequences, compare_level

    marks = tuple(sorted({min(5, steps), min(25, steps)}))
    seqs = action_sequences(level, ["random", "held"], steps=steps)
    print(f"{level}: position drift from the reference (m, max/mean over bodies and 4 sequences), {steps} steps")
    for name, port in (("port", SceneBatch), ("overshooting", OvershootingMotors)):
        result = compare_level(level, seqs, marks, port=port)
        for kind in ("random", "held"):
            drift = "  ".join(f"@{t} {d['position_max']:.3f}/{d['position_mean']:.3f}"
                              for t, d in ((t, result[kind]["drift"][str(t)]) for t in marks))
            print(f"  {name:12s} {kind:6s} {drift}  same end {result[kind]['same_end']}/{result[kind]['sequences']}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from rapac_rl.envs.kinetix import LEVELS

    parser = ArgumentParser(prog="python scripts/kinetix_motor_law_probe.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("level", choices=LEVELS, help="a Kinetix level with motors")
    parser.add_argument("--action", type=float_vector(6),
                        help="the action held throughout, 6 comma-separated numbers (needed without --drift)")
    parser.add_argument("--drift", action="store_true",
                        help="the fidelity comparison's drift (4 random and 4 held sequences) instead")
    parser.add_argument("--steps", type=positive_int, default=7, help="control steps (default: 7)")
    args = parser.parse_args(argv)
    if args.action is None and not args.drift:
        parser.error("give --action A (6 comma-separated numbers) or --drift")

    from rapac_rl.envs.kinetix.reference import ReferenceKinetix, reference_available
    from rapac_rl.envs.kinetix.reference_env import rigid_state
    from rapac_rl.envs.kinetix.scene import load_scene

    port, overshooting = SceneBatch(args.level), OvershootingMotors(args.level)
    plan = port.plan
    if not plan.motors:
        raise fail(f"{args.level} has no motors")
    if not reference_available():
        raise fail("the reference venv is missing: run scripts/kinetix_reference_setup.sh first")
    if args.drift:
        return print_drift(args.level, args.steps)
    action = np.asarray([args.action])
    scene, gap = load_scene(args.level), 0.0
    reference = ReferenceKinetix(args.level, 1)
    print(f"{args.level}, --action {','.join(f'{v:g}' for v in args.action)}: w_b - w_a of motors "
          + ", ".join(f"{k} (binding {m.binding}, target {m.target_speed * action[0, m.binding]:+.2f})"
                      for k, m in enumerate(plan.motors)))
    try:
        for t in range(1, args.steps + 1):
            port.step(action)
            overshooting.step(action)
            out = reference.step(action.astype(np.float32))
            gaps = pivot_gaps(scene, overshooting.body_poses())[0]
            gap = max(gap, float(gaps.max()) if gaps.size else 0.0)
            rows = (("port", port.get_state()), ("overshooting", overshooting.get_state()),
                    ("reference", rigid_state(plan, out)))
            print(f"step {t:3d}  " + "  ".join(
                f"{name} " + " ".join(f"{s:+7.2f}" for s in relative_spins(plan, state)) for name, state in rows))
    finally:
        reference.close()
    print(f"largest revolute-joint gap of the overshooting variant: {gap:.3f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
