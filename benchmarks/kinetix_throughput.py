"""Throughput of the batched Kinetix env against a bare pymunk loop over the same spaces.

For each level, with the same random action sequence (uniform in the action box, no
execution noise) and no resets in any loop (finished copies keep simulating):

- ``floor``: a plain Python loop over the env's own pymunk spaces applying the actions as
  a hand-written simulator would (the motor law through each ``SimpleMotor``'s rate and
  torque limit, thrusters through ``apply_force_at_world_point`` at the step's pose) and calling ``space.step`` twice
  per control step, every copy at each control step in turn; it reads nothing back and
  does not clip velocities.
- ``env``: ``make_env("kinetix/<level>", num_envs=N).step(td)``, the whole torchrl step
  (noise off): physics, reward, done flags, observation and the TensorDict.
- ``physics``: only the ``space.step`` calls (no controls), the cost no loop can avoid.

Each loop starts from a fresh reset (outside the timing); the loops are interleaved and
the best of ``--repeats`` timings of each is kept, which matters on a shared machine.

Run ``python benchmarks/kinetix_throughput.py --help`` for the options.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import torch

from rapac_rl.envs import make_env
from rapac_rl.envs.kinetix import LEVELS
from rapac_rl.envs.kinetix.builder import MOTOR_DECAY, MOTOR_LIMIT_TAPER, PHYSICS_DT
from rapac_rl.envs.kinetix.env import execute_action


def floor_loop(env, actions: np.ndarray) -> None:
    """Steps ``env``'s pymunk spaces directly, with per-body Python calls.

    Step-major like any batched env (each control step visits every copy), since a
    policy needs every copy's observation before it can choose the next actions.
    """
    plan = env.sim.plan
    copies = [(c.space, [(c.bodies[m.a] if m.a >= 0 else None,
                          c.bodies[m.b] if m.b >= 0 else None, motor, m)
                         for motor, m in zip(c.motors, plan.motors)],
               [(c.bodies[t.body], t) for t in plan.thrusters]) for c in env.sim.copies]
    for step_actions in actions.tolist():
        for (space, motors, thrusters), act in zip(copies, step_actions):
            for _ in range(2):
                for body_a, body_b, motor, m in motors:
                    a = act[m.binding]
                    w_a = body_a.angular_velocity if body_a else 0.0
                    w_b = body_b.angular_velocity if body_b else 0.0
                    target = m.target_speed * a
                    impulse = abs(m.gain * math.tanh(MOTOR_DECAY * (w_b - w_a - target))) if a else 0.0
                    if impulse and m.limits:
                        rel = ((body_b.angle if body_b else 0.0)
                               - (body_a.angle if body_a else 0.0) + m.angle_offset)
                        lo, hi = m.limits[0] + MOTOR_LIMIT_TAPER, m.limits[1] - MOTOR_LIMIT_TAPER
                        excess = rel - min(max(rel, lo), hi)
                        if excess and (excess > 0) == (a > 0):
                            impulse *= max(0.0, 1.0 - abs(excess) / MOTOR_LIMIT_TAPER)
                    motor.rate = -target
                    motor.max_force = impulse / PHYSICS_DT
                for body, t in thrusters:
                    a = act[4 + t.binding]
                    if a:
                        angle = body.angle + body.angular_velocity * PHYSICS_DT
                        cos, sin = math.cos(angle), math.sin(angle)
                        (fx, fy), (px, py), centre = t.local_force, t.local_point, body.position
                        body.apply_force_at_world_point((a * (cos * fx - sin * fy), a * (sin * fx + cos * fy)),
                                                        (centre.x + cos * px - sin * py, centre.y + sin * px + cos * py))
                space.step(PHYSICS_DT)


def physics_loop(env, steps: int) -> None:
    spaces = [c.space for c in env.sim.copies]
    for _ in range(steps):
        for space in spaces:
            space.step(PHYSICS_DT)
            space.step(PHYSICS_DT)


def env_loop(env, actions: torch.Tensor, td) -> None:
    for action in actions:
        td.set("action", action)
        td = env.step(td)["next"]


def best_times(loops: dict, env, repeats: int) -> dict[str, float]:
    """Best wall time of each loop, the loops interleaved, each from a fresh reset."""
    times = {name: [] for name in loops}
    for _ in range(repeats):
        for name, loop in loops.items():
            td = env.reset()
            start = time.perf_counter()
            loop(td)
            times[name].append(time.perf_counter() - start)
    return {name: min(t) for name, t in times.items()}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--levels", nargs="+", default=list(LEVELS), choices=LEVELS)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--steps", type=int, default=128, help="control steps per timing")
    parser.add_argument("--repeats", type=int, default=5, help="timings per loop (best kept)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)

    print(f"num_envs={args.num_envs}, {args.steps} control steps, best of {args.repeats}; "
          "env-steps/s")
    print(f"{'level':18s} {'floor':>9s} {'env':>9s} {'env/floor':>9s} {'physics':>9s}")
    ratios = []
    for level in args.levels:
        env = make_env(f"kinetix/{level}", num_envs=args.num_envs, seed=args.seed,
                       action_noise=0.0)
        rng = np.random.default_rng(args.seed)
        raw = rng.uniform(-1.0, 1.0, size=(args.steps, args.num_envs, 6))
        executed = execute_action(raw.copy())  # what the env executes from ``raw``
        actions = torch.as_tensor(raw, dtype=torch.float32)
        env_loop(env, actions[:4], env.reset())  # warm-up
        n = args.steps * args.num_envs
        times = best_times({
            "floor": lambda td: floor_loop(env, executed),
            "env": lambda td: env_loop(env, actions, td),
            "physics": lambda td: physics_loop(env, args.steps),
        }, env, args.repeats)
        floor, ours, physics = (n / times[k] for k in ("floor", "env", "physics"))
        ratios.append(ours / floor)
        print(f"{level:18s} {floor:9.0f} {ours:9.0f} {ours / floor:9.2f} {physics:9.0f}")
    print(f"min env/floor ratio: {min(ratios):.2f}")


if __name__ == "__main__":
    main()
