"""Records MPPI expert demonstrations of a Kinetix level into a memory-mapped TensorDict.

    python -m rapac_rl.demos kinetix/cartpole_thrust --episodes 500 --out data/demos/cartpole_thrust

Episodes are written in chunks (``--chunk`` episodes each); ``metadata.json`` is replaced
atomically after every chunk and lists the finished episodes, so running the same command
again after an interruption continues with the next unfinished episodes, with the same
per-episode seeds. Load the result with :func:`rapac_rl.data.load_demos`. The format is
described in :mod:`rapac_rl.data.demos`.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m rapac_rl.demos",
        description="Record delay-free MPPI expert episodes of a Kinetix level (resumable).")
    parser.add_argument("env", help="kinetix/<level>, e.g. kinetix/cartpole_thrust")
    parser.add_argument("--episodes", type=int, default=500, help="episodes in all (default 500)")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="run seed; episode e uses "
                        "episode_seed(seed, e) for the action noise and the planner")
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    parser.add_argument("--chunk", type=int, default=10, help="episodes per stored chunk")
    parser.add_argument("--samples", type=int, help="override the planner's sample count")
    parser.add_argument("--horizon", type=int, help="override the planning horizon")
    return parser.parse_args(argv)


def _level(env_name: str) -> str:
    family, _, level = env_name.partition("/")
    if family != "kinetix" or not level:
        raise SystemExit(f"expected kinetix/<level>, got {env_name!r}")
    return level


def record_episodes(level: str, overrides: dict, seed: int, episodes: list[int],
                    progress=None) -> dict[int, dict]:
    """Runs the expert on ``episodes`` (ids) of ``level``; returns id -> per-step records."""
    import torch

    from rapac_rl.envs.kinetix import make_kinetix_env
    from rapac_rl.experts import MPPIExpert, expert_config
    from rapac_rl.experts.episodes import episode_seed, run_episode

    torch.set_num_threads(1)
    env = make_kinetix_env(level, num_envs=1)
    expert = MPPIExpert(env, expert_config(level, **overrides))
    out = {}
    for episode in episodes:
        out[episode] = run_episode(env, expert, episode_seed(seed, episode), record=True).records
        if progress is not None:
            progress(out[episode])
    return out


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    level = _level(args.env)
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    from rapac_rl.data.demos import add_chunk, finished_episodes, new_metadata, read_metadata
    from rapac_rl.envs.kinetix import LEVELS
    from rapac_rl.experts import expert_config

    if level not in LEVELS:
        raise SystemExit(f"unknown level {level!r}; expected one of {LEVELS}")
    overrides = {k: getattr(args, k) for k in ("samples", "horizon") if getattr(args, k)}
    expert = {"name": "mppi", "config": expert_config(level, **overrides).to_dict()}
    args.out.mkdir(parents=True, exist_ok=True)
    meta = read_metadata(args.out)
    if meta is None:
        meta = new_metadata(level, args.seed, args.episodes, expert, action_noise=0.1,
                            max_steps=256)
    elif (meta["level"], meta["seed"], meta["expert"]) != (level, args.seed, expert):
        raise SystemExit(f"{args.out} holds demonstrations of another level, seed or expert")
    meta["episodes_requested"] = args.episodes
    done = finished_episodes(meta)
    todo = [e for e in range(args.episodes) if e not in done]
    chunks = [todo[i:i + args.chunk] for i in range(0, len(todo), args.chunk)]
    bar = tqdm(total=args.episodes, initial=len(done), unit="episode", desc=level)

    def finish(records: dict[int, dict]) -> None:
        nonlocal meta
        meta = add_chunk(args.out, meta, records)
        bar.set_postfix(success=f"{meta['success_rate']:.3f}")

    if args.workers <= 1:
        for chunk in chunks:
            finish(record_episodes(level, overrides, args.seed, chunk,
                                   progress=lambda _: bar.update(1)))
    else:
        with ProcessPoolExecutor(args.workers) as pool:
            jobs = [pool.submit(record_episodes, level, overrides, args.seed, c) for c in chunks]
            for job in jobs:  # in order, so chunks are listed by episode id
                records = job.result()
                bar.update(len(records))
                finish(records)
    bar.close()
    print(f"{meta['episodes']} episodes, {meta['steps']} steps, success rate "
          f"{meta['success_rate']:.3f} -> {args.out}")


if __name__ == "__main__":
    main()
