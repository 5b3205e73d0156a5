"""How much of the MPPI expert's action at a state is its own sampling noise.

    python scripts/kinetix_label_spread.py --level mjc_walker --episodes 3 --every 10 \
        --out results/kinetix_label_spread/mjc_walker.json
    python scripts/kinetix_label_spread.py --level mjc_walker --episodes 3 --every 10 \
        --samples 256 --iterations 4 --out results/kinetix_label_spread/mjc_walker_s256_i4.json

Runs the level's delay-free expert (the demonstrations' config, seeds and timeline,
:func:`rapac_rl.experts.run_episode`) for ``--episodes`` episodes, and every ``--every``
steps keeps the physical state and the expert's warm start there. From each kept state a
probe planner (the level's config, or ``--samples``/``--iterations`` instead) plans the
step again ``--replans`` times with fresh random samples, once from the expert's warm start
(what a demonstration's label depends on) and once cold (from the config's initial plan:
what the state alone determines). It prints, over the planned action entries, the std of
the first action across re-plans of one state (the label noise) against the std of the
per-state means across states (the signal), and writes them to ``--out`` (JSON, atomically).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from rapac_rl.arguments import positive_int
from rapac_rl.atomic_files import write_json_atomic


class KeepingStates:
    """The expert as :func:`~rapac_rl.experts.run_episode`'s planner, keeping every ``every``-th
    request's physical state, warm start and the shift the expert plans it with."""

    def __init__(self, expert, every: int) -> None:
        self.expert, self.every, self.kept, self.calls = expert, every, [], 0

    @property
    def horizon(self) -> int:
        return self.expert.horizon

    @property
    def rng(self):
        return self.expert.rng

    @rng.setter
    def rng(self, value) -> None:
        self.expert.rng = value

    def reset(self) -> None:
        self.expert.reset()

    def plan(self, env_index: int = 0, shift: int = 0, committed=None):
        if self.calls % self.every == 0:
            self.kept.append((self.expert.env.get_physics_state([env_index])[0], self.expert.warm_start(env_index),
                              shift))
        self.calls += 1
        return self.expert.plan(env_index, shift=shift, committed=committed)


def spread(actions: np.ndarray) -> dict:
    """Label noise and signal of first actions [states, replans, entries]."""
    within = float(actions.std(axis=1).mean())
    between = float(actions.mean(axis=1).std(axis=0).mean())
    return {"within_state_std": within, "between_state_std": between,
            "noise_share": within / float(np.sqrt(within ** 2 + between ** 2))}


def main() -> None:
    parser = argparse.ArgumentParser(prog="python scripts/kinetix_label_spread.py", description=__doc__.split("\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n", 2)[2])
    parser.add_argument("--level", required=True)
    parser.add_argument("--episodes", type=positive_int, default=3)
    parser.add_argument("--every", type=positive_int, default=10, help="keep every N-th state (default: 10)")
    parser.add_argument("--replans", type=positive_int, default=8, help="re-plans per kept state (default: 8)")
    parser.add_argument("--samples", type=positive_int, help="the probe's sample count (default: the level's)")
    parser.add_argument("--iterations", type=positive_int, help="the probe's MPPI iterations (default: the level's)")
    parser.add_argument("--seed", type=int, default=0, help="the demonstrations' run seed (default: 0)")
    parser.add_argument("--out", type=Path, required=True, help="JSON file written")
    args = parser.parse_args()

    from rapac_rl.envs.kinetix import LEVELS, make_kinetix_env
    from rapac_rl.experts import MPPIExpert, expert_config
    from rapac_rl.experts.episodes import episode_seed, run_episode
    from rapac_rl.progress import progress_bar

    if args.level not in LEVELS:
        parser.error(f"--level {args.level!r} is not one of {LEVELS}")
    env = make_kinetix_env(args.level, num_envs=1)
    keeper = KeepingStates(MPPIExpert(env, expert_config(args.level)), args.every)
    for episode in range(args.episodes):
        keeper.calls = 0
        run_episode(env, keeper, episode_seed(args.seed, episode))
    overrides = {k: getattr(args, k) for k in ("samples", "iterations") if getattr(args, k)}
    probe = MPPIExpert(env, expert_config(args.level, **overrides))
    first = {"warm": [], "cold": []}
    bar = progress_bar(len(keeper.kept), f"{args.level} re-plans")
    for i, (state, warm, shift) in enumerate(keeper.kept):
        for start in first:
            row = []
            for r in range(args.replans):
                probe.rng = np.random.default_rng([args.seed, i, r, start == "cold"])
                probe.reset()
                if start == "warm":
                    probe.set_warm_start(0, warm)
                row.append(probe.plan(0, shift=shift if start == "warm" else 0, state=state)[0][probe.entries])
            first[start].append(row)
        bar.update(1)
    bar.close()
    result = {"level": args.level, "episodes": args.episodes, "every": args.every, "replans": args.replans,
              "seed": args.seed, "states": len(keeper.kept), "probe": dataclasses.asdict(probe.config.planner),
              **{start: spread(np.asarray(rows)) for start, rows in first.items()}}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(args.out, result)
    p = probe.config.planner
    print(f"{args.level}: {len(keeper.kept)} states, {args.replans} re-plans each, probe {p.samples} samples x "
          f"{p.iterations} iterations")
    for start in first:
        s = result[start]
        print(f"  from the {start:4s} start: label noise {s['within_state_std']:.3f}, signal "
              f"{s['between_state_std']:.3f}, noise share {s['noise_share']:.2f}")


if __name__ == "__main__":
    main()
