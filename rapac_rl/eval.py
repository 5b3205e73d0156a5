"""``python -m rapac_rl.eval``: success rate versus inference delay, from delayed rollouts.

Every cell (task, method, delay, seed) runs ``--episodes`` episodes through
``DelayedActionChunk`` with torchrl collectors and is appended to ``OUT/results.json`` as
soon as it finishes; a rerun skips finished cells. A table (mean +- std across seeds)
is printed and ``OUT/success_vs_delay.png`` is drawn.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

DEFAULT_TASK = "gym/Pendulum-v1"


def parse_int_list(text: str) -> list[int]:
    """``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,2,5"`` -> [0, 2, 5]."""
    values: list[int] = []
    try:
        for part in text.split(","):
            lo, sep, hi = part.partition("-")
            values += list(range(int(lo), int(hi) + 1)) if sep else [int(lo)]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers like '0-4' or '0,2,4', got {text!r}") from None
    return values


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m rapac_rl.eval",
        description=__doc__.split("\n\n")[0] + "\n\nWith no arguments: a scripted chunk planner "
        "on gym/Pendulum-v1 (naive, pending-aware, response-blind), d = 0..4, 3 seeds x 50 episodes.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--task", default=DEFAULT_TASK, help="environment name (default: %(default)s)")
    parser.add_argument("--methods", default="naive,pending-aware,response-blind", help="comma-separated methods (default: %(default)s)")
    parser.add_argument("--delays", type=parse_int_list, default=parse_int_list("0-4"), help="delays in control steps, e.g. 0-4 (default: 0-4)")
    parser.add_argument("--seeds", type=parse_int_list, default=[0, 1, 2], help="evaluation seeds, e.g. 0,1,2 (default: 0,1,2)")
    parser.add_argument("--episodes", type=int, default=50, help="episodes per cell (default: %(default)s)")
    parser.add_argument("--horizon", type=int, default=8, help="chunk length H (default: %(default)s)")
    parser.add_argument("--execute", type=int, default=4, help="steps between requests K (default: %(default)s)")
    parser.add_argument("--action-noise", type=float, default=None,
                        help="std of noise on executed actions (default: the task's, 0.3 on Pendulum, 0.1 on Kinetix as in RTC)")
    parser.add_argument("--num-envs", type=int, default=25, help="env copies per worker (default: %(default)s)")
    parser.add_argument("--workers", type=int, default=1, help="collector processes; >1 uses MultiSyncCollector (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: runs/eval/<task>)")
    parser.add_argument("--checkpoints", type=Path, default=Path("checkpoints"),
                        help="trained policies, as CHECKPOINTS/<task>/seed<s>/<method>/final.pt (default: %(default)s)")
    parser.add_argument("--ablation", action="store_true",
                        help="run the cumulative variants of the paper's Table I instead of --methods and print that table")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be >= 1, got {args.episodes}")
    if max(args.delays) > args.execute or min(args.delays) < 0:
        raise SystemExit(f"--delays must lie in 0..execute={args.execute}, got {args.delays}")

    from tqdm.auto import tqdm

    from rapac_rl.envs import make_env
    from torchrl.envs import Compose

    from rapac_rl.methods import MethodContext, ablation_rows, default_action_noise, methods_for
    from rapac_rl.results import (
        ResultStore, format_ablation_table, format_table, plot_success_vs_delay, standard_error, summarize,
    )
    from rapac_rl.rollouts import collect_episodes, success_rate
    from rapac_rl.transforms import DelayedActionChunk

    available = methods_for(args.task)
    names = [m for _, m in ablation_rows(args.task)] if args.ablation else [m for m in args.methods.split(",") if m]
    unknown = [m for m in names if m not in available]
    if unknown:
        raise SystemExit(f"unknown method(s) {unknown} for {args.task}; available: {sorted(available)}")
    noise = default_action_noise(args.task) if args.action_noise is None else args.action_noise
    out = args.out or Path("runs/eval") / args.task.replace("/", "_")
    store = ResultStore(out / "results.json")
    cells = [(m, d, s) for s in args.seeds for m in names for d in args.delays]
    todo = [c for c in cells if not store.has(task=args.task, method=c[0], delay=c[1], seed=c[2])]
    print(f"{args.task}: {len(cells)} cells, {len(cells) - len(todo)} already in {store.path}")
    for name, delay, seed in tqdm(todo, desc="cells"):
        method = available[name]
        built = method.build(MethodContext(args.task, seed, args.horizon, args.execute, args.checkpoints))

        def create_env(delay=delay, built=built):
            env = make_env(args.task, num_envs=args.num_envs, action_noise=noise)
            executor = DelayedActionChunk(args.horizon, args.execute, delay, alignment=built.alignment)
            return env.append_transform(Compose(built.corrector(), executor) if built.corrector else executor)

        start = time.time()
        records = collect_episodes(
            create_env, built.actor, args.episodes,
            num_workers=args.workers, seed=seed, description=f"{name} d={delay} seed={seed}",
        )
        rate, se = success_rate(records)
        store.add(
            {
                "task": args.task, "method": name, "delay": delay, "seed": seed,
                "episodes": len(records), "success_rate": rate, "success_se": standard_error(rate, len(records)),
                "mean_return": sum(r.episode_return for r in records) / len(records),
                "starved_steps": sum(r.starved_steps for r in records),
                "horizon": args.horizon, "execute": args.execute, "action_noise": noise,
                "description": method.description, "checkpoint": built.checkpoint,
                "seconds": round(time.time() - start, 2),
            }
        )
    wanted = [r for r in store.records if r["task"] == args.task and r["method"] in names and r["delay"] in args.delays and r["seed"] in args.seeds]
    summary = summarize(wanted)
    print(format_table(summary, args.delays))
    if args.ablation:
        delays = sorted(args.delays)
        low, high = delays[: (len(delays) + 1) // 2], delays[(len(delays) + 1) // 2 :]
        if not high:
            raise SystemExit(f"--ablation needs at least two delays, got {delays}")
        print(format_ablation_table(wanted, ablation_rows(args.task), low, high, sorted({delays[0], low[-1], delays[-1]})))
    plot = out / "success_vs_delay.png"
    plot_success_vs_delay(summary, args.task, plot, f"{args.task} (H={args.horizon}, K={args.execute})")
    print(f"results: {store.path}\nplot: {plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
