"""``python -m rapac_rl.eval``: success rate versus inference delay, from delayed rollouts.

Every cell (task, method, delay, seed, noise scale) runs ``--episodes`` episodes through
``DelayedActionChunk`` with torchrl collectors and is appended to ``OUT/results.json`` as
soon as it finishes; a rerun skips finished cells. A table (mean +- std across seeds, and
with several tasks their equal-weight mean) is printed and ``OUT/success_vs_delay.png``
is drawn.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

DEFAULT_TASK = "kinetix/cartpole_thrust"
DEFAULT_CHECKPOINTS = Path("pretrained")
"""The small checkpoint set shipped with the repository (one training seed on the default task)."""


def parse_tasks(text: str) -> list[str]:
    """``"kinetix/a,kinetix/b"`` -> both; ``"kinetix/all"`` -> the 12 Kinetix levels."""
    from rapac_rl.envs import list_envs

    tasks: list[str] = []
    for name in filter(None, text.split(",")):
        if name.endswith("/all"):
            family = [t for t in list_envs() if t.startswith(name[: -len("all")])]
            if not family:
                raise argparse.ArgumentTypeError(f"no tasks in family {name!r}")
            tasks += family
        else:
            tasks.append(name)
    if not tasks:
        raise argparse.ArgumentTypeError(f"no task in {text!r}")
    return list(dict.fromkeys(tasks))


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
        description=__doc__.split("\n\n")[0] + "\n\nWith no arguments: Naive, RTC, A2C2 and RAPAC-DP "
        f"on {DEFAULT_TASK} from the shipped checkpoints ({DEFAULT_CHECKPOINTS}/), d = 0..4, 200 episodes "
        "per cell. gym/Pendulum-v1 compares a scripted planner (naive, pending-aware, response-blind).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--task", type=parse_tasks, default=[DEFAULT_TASK],
                        help=f"environment name(s), comma-separated; kinetix/all is the 12 levels (default: {DEFAULT_TASK})")
    parser.add_argument("--methods", default=None,
                        help="comma-separated methods (default: the task's main comparison: naive,rtc,a2c2,rapac; "
                        "naive,pending-aware,response-blind on gym/Pendulum-v1)")
    parser.add_argument("--delays", type=parse_int_list, default=parse_int_list("0-4"), help="delays in control steps, e.g. 0-4 (default: 0-4)")
    parser.add_argument("--seeds", type=parse_int_list, default=[0],
                        help="seeds, e.g. 0,1,2: the training seed of learned methods' checkpoints, and the "
                        "rollout seed (default: 0)")
    parser.add_argument("--episodes", type=int, default=200, help="episodes per cell (default: %(default)s)")
    parser.add_argument("--horizon", type=int, default=None, help="chunk length H (default: 16 on RoboMimic, else 8)")
    parser.add_argument("--execute", type=int, default=None,
                        help="steps between requests K (default: 8 on RoboMimic, else 4)")
    parser.add_argument("--action-noise", type=float, default=None,
                        help="std of noise on executed actions (default: the task's, 0.3 on Pendulum, 0.1 on Kinetix as in RTC)")
    parser.add_argument("--noise-scale", type=float, default=None,
                        help="learned policies: scale of the sampler's initial noise, 0 for the deterministic "
                        "chunk (default: the task's, 0 on Kinetix, 1 on RoboMimic)")
    parser.add_argument("--num-envs", type=int, default=25, help="env copies per worker (default: %(default)s)")
    parser.add_argument("--workers", type=int, default=1, help="collector processes; >1 uses MultiSyncCollector (default: %(default)s)")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch CPU threads per process (default: %(default)s; more threads than free cores "
                        "slows small policies down many times over)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: runs/eval/<task>, runs/eval/<family>_<n>tasks for several)")
    parser.add_argument("--checkpoints", type=Path, default=DEFAULT_CHECKPOINTS,
                        help="trained policies, as CHECKPOINTS/<task>/seed<s>/<trained>/final.pt; python -m "
                        "rapac_rl.train writes them under checkpoints/ in docs/results (default: %(default)s, "
                        "the shipped set)")
    parser.add_argument("--ablation", action="store_true",
                        help="run the cumulative variants of the paper's Table I instead of --methods and print that table")
    parser.add_argument("--remote", default=None, metavar="ws://HOST:PORT",
                        help="evaluate the method python -m rapac_rl.serve serves there, in wall-clock time at "
                        "--control-hz: --delays are then the delays the client expects (conditions on), records add "
                        "the measured ones and OUT/traces/ the round trips (docs/remote.md)")
    parser.add_argument("--control-hz", type=float, default=30.0,
                        help="with --remote: control steps per second (default: %(default)s, Kinetix's rate)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be >= 1, got {args.episodes}")
    from rapac_rl.methods import default_chunking

    chunking = {default_chunking(t) for t in args.task}
    if len(chunking) > 1 and (args.horizon is None or args.execute is None):
        raise SystemExit(f"--task mixes tasks with different chunk defaults {sorted(chunking)}; pass --horizon and --execute")
    horizon, execute = default_chunking(args.task[0])
    args.horizon = horizon if args.horizon is None else args.horizon
    args.execute = execute if args.execute is None else args.execute
    if max(args.delays) > args.execute or min(args.delays) < 0:
        raise SystemExit(f"--delays must lie in 0..execute={args.execute}, got {args.delays}")

    import torch
    from torchrl.envs import Compose
    from tqdm.auto import tqdm

    from rapac_rl.envs import make_env
    from rapac_rl.methods import (
        MethodContext,
        ablation_rows,
        default_action_noise,
        default_methods,
        default_noise_scale,
        methods_for,
    )
    from rapac_rl.policies.generator_actor import check_noise_scale
    from rapac_rl.results import (
        ResultStore,
        format_ablation_table,
        format_table,
        plot_success_vs_delay,
        summarize,
    )
    from rapac_rl.rollouts import collect_episodes, success_rate
    from rapac_rl.transforms import DelayedActionChunk

    if args.noise_scale is not None:
        try:
            check_noise_scale(args.noise_scale)
        except ValueError as error:
            raise SystemExit(f"error: --noise-scale: {error}") from None
    torch.set_num_threads(args.threads)
    tasks = args.task
    available = methods_for(tasks[0])
    if any(methods_for(t) is not available for t in tasks):
        raise SystemExit(f"--task mixes tasks with different method sets: {tasks}")
    if args.ablation:
        names = [m for _, m in ablation_rows(tasks[0])]
    elif args.methods:
        names = [m for m in args.methods.split(",") if m]
    else:
        names = default_methods(tasks[0])
    if args.remote:
        from rapac_rl.remote import PolicyClient

        try:
            with PolicyClient(args.remote) as client:
                served = client.metadata["method"]
        except (ConnectionError, ValueError) as error:
            raise SystemExit(f"error: --remote {args.remote}: {error}") from None
        names = names if args.methods else [served]
    unknown = [m for m in names if m not in available]
    if unknown:
        raise SystemExit(f"unknown method(s) {unknown} for {tasks[0]}; available: {sorted(available)}")
    out = args.out or Path("runs/eval") / (
        tasks[0].replace("/", "_") if len(tasks) == 1 else f"{tasks[0].split('/')[0]}_{len(tasks)}tasks")
    store = ResultStore(out / "results.json")
    cells = [(t, m, d, s) for t in tasks for s in args.seeds for m in names for d in args.delays]
    noise_scales = {t: default_noise_scale(t) if args.noise_scale is None else args.noise_scale for t in tasks}
    todo = [c for c in cells
            if not store.has(task=c[0], method=c[1], delay=c[2], seed=c[3], noise_scale=noise_scales[c[0]])]
    print(f"{', '.join(tasks)}: {len(cells)} cells, {len(cells) - len(todo)} already in {store.path}")
    for task, name, delay, seed in tqdm(todo, desc="cells"):
        method = available[name]
        noise = default_action_noise(task) if args.action_noise is None else args.action_noise
        built = method.build(MethodContext(task, seed, args.horizon, args.execute, args.checkpoints,
                                           noise_scales[task]))

        def create_env(task=task, noise=noise, delay=delay, built=built):
            env = make_env(task, num_envs=args.num_envs, action_noise=noise)
            executor = DelayedActionChunk(args.horizon, args.execute, delay, alignment=built.alignment)
            return env.append_transform(Compose(built.corrector(), executor) if built.corrector else executor)

        start, extra = time.time(), {}
        if args.remote:
            from rapac_rl.remote.evaluation import evaluate_remote

            records, extra = evaluate_remote(
                args.remote, create_env, args.episodes, method=name, checkpoint=built.checkpoint,
                control_hz=args.control_hz, seed=seed, trace_path=out / "traces" / f"{task.replace('/', '_')}_{name}_d{delay}_seed{seed}.json",
                description=f"{task} {name} d={delay} seed={seed} via {args.remote}")
        else:
            records = collect_episodes(
                create_env, built.actor, args.episodes,
                num_workers=args.workers, seed=seed, description=f"{task} {name} d={delay} seed={seed}",
            )
        rate, se = success_rate(records)
        store.add(
            {
                "task": task, "method": name, "delay": delay, "seed": seed,
                "episodes": len(records), "success_rate": rate, "success_se": se,
                "mean_return": sum(r.episode_return for r in records) / len(records),
                "starved_steps": sum(r.starved_steps for r in records),
                "horizon": args.horizon, "execute": args.execute, "action_noise": noise,
                "noise_scale": noise_scales[task],
                "description": method.description, "checkpoint": built.checkpoint,
                "seconds": round(time.time() - start, 2), **extra,
            }
        )
    wanted = [r for r in store.records if r["task"] in tasks and r["method"] in names
              and r["delay"] in args.delays and r["seed"] in args.seeds
              and store.field(r, "noise_scale") == noise_scales[r["task"]]]
    summary = summarize(wanted)
    print(format_table(summary, args.delays))
    if args.ablation:
        delays = sorted(args.delays)
        low, high = delays[: (len(delays) + 1) // 2], delays[(len(delays) + 1) // 2 :]
        if not high:
            raise SystemExit(f"--ablation needs at least two delays, got {delays}")
        print(format_ablation_table(wanted, ablation_rows(tasks[0]), low, high, sorted({delays[0], low[-1], delays[-1]})))
    plot = out / "success_vs_delay.png"
    plot_success_vs_delay(summary, plot, f"H={args.horizon}, K={args.execute}")
    print(f"results: {store.path}\nplot: {plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
