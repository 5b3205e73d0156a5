"""Success rate of the MPPI expert per level, delay-free and on 4-step-stale states.

Writes ``<out>/results.json`` after every episode (so an interrupted run resumes where it
stopped: the same per-episode seeds, no episode run twice) and prints a markdown table.

Example (from a shell):
    python -m rapac_rl.cli.kinetix_expert_eval --levels cartpole_thrust --episodes 200 \\
        --out runs/experts/eval
    python -m rapac_rl.cli.kinetix_expert_eval --out runs/experts/eval --table   # table only
    python -m rapac_rl.cli.kinetix_expert_eval --out runs/experts/eval --table --demos data/demos

``--demos`` adds a column with each level's recorded demonstrations (``python -m
rapac_rl.demos``): the same delay-free expert over more episodes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from rapac_rl.arguments import non_negative_int, positive_int
from rapac_rl.atomic_files import write_json_atomic
from rapac_rl.results import standard_error

# (delay d, request interval s, planner knows its committed actions)
MODES: dict[str, tuple[int, int, bool]] = {
    "free": (0, 1, False),
    "open4": (0, 4, False),
    "stale4": (4, 4, False),
    "stale4_aware": (4, 4, True),
}
#: The version of run_episode's timeline, kept with each mode's episodes (``"timeline"``). 1 (no
#: entry): the loop before the executor drove the expert, which never installed a re-planned
#: chunk when delay == interval (stale4's episodes ran their first plan open loop, then held
#: its last action); 2: :class:`~rapac_rl.transforms.DelayedActionChunk`'s timeline. The two
#: agree when delay < interval (free, open4), so only those episodes may be continued.
TIMELINE = 2
ALL_LEVELS = (
    "grasp_easy", "catapult", "cartpole_thrust", "hard_lunar_lander", "mjc_half_cheetah",
    "mjc_swimmer", "mjc_walker", "h17_unicycle", "chain_lander", "catcher_v3", "trampoline",
    "car_launch",
)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m rapac_rl.cli.kinetix_expert_eval",
        description="Success rate of the MPPI expert per Kinetix level and execution mode.")
    parser.add_argument("--levels", nargs="+", default=list(ALL_LEVELS), metavar="LEVEL", choices=ALL_LEVELS,
                        help=f"Kinetix levels, space-separated, of: {' '.join(ALL_LEVELS)} (default: all 12)")
    parser.add_argument("--modes", nargs="+", default=["free", "stale4"], choices=list(MODES),
                        help="free: re-plan every step; open4: re-plan every 4 steps from "
                             "the current state, 4 steps open loop (a K = 4 chunk policy at "
                             "d = 0); stale4: re-plan every 4 steps from a state 4 steps old "
                             "(request alignment); stale4_aware: same, planning through the "
                             "4 committed actions")
    parser.add_argument("--episodes", type=positive_int, default=200,
                        help="episodes per level and mode, >= 1 (default: 200)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="episode i of a level uses seed + i, >= 0 (default: 0)")
    parser.add_argument("--out", type=Path, required=True, help="folder for results.json")
    parser.add_argument("--samples", type=int, help="override the planner's sample count")
    parser.add_argument("--horizon", type=int, help="override the planning horizon")
    parser.add_argument("--iterations", type=int, help="override MPPI iterations per call")
    parser.add_argument("--from-state", action="store_true", default=None,
                        help="plan every step from the initial plan with the same noise draws: the action a "
                             "function of the state alone (PlannerConfig.from_state)")
    parser.add_argument("--table", action="store_true", help="only print the table of --out")
    parser.add_argument("--demos", type=Path, metavar="DIR",
                        help="also tabulate the expert's success in DIR/<level>/ demonstrations")
    return parser.parse_args(argv)


def _rate_cell(successes: list[bool]) -> str:
    if not successes:
        return "-"
    rate = sum(successes) / len(successes)
    return f"{rate:.3f} ± {standard_error(rate, len(successes)):.3f} ({len(successes)})"


def demo_successes(results: dict, folder: Path) -> dict[str, list[bool]]:
    """Per-episode success of every level's demonstrations under ``folder``.

    A level whose demonstrations were recorded with another expert config than the one in
    ``results`` is refused: the two columns would not describe the same expert.
    """
    from rapac_rl.data.demos import read_metadata

    found = {}
    for level, entry in results.items():
        meta = read_metadata(folder / level)
        if meta is None:
            continue
        if meta["expert"]["config"] != entry["config"]:
            raise SystemExit(f"{folder / level} was recorded with another expert config "
                             f"than {level}'s in results.json")
        found[level] = list(meta["episode_success"].values())
    return found


def markdown_table(results: dict, modes: list[str] | None = None,
                   demos: dict[str, list[bool]] | None = None) -> str:
    """One row per level: success rate +- standard error (episodes) for every mode.

    ``demos`` (level -> per-episode success of its demonstrations) adds a "demos" column.
    """
    modes = modes or [m for m in MODES if any(m in r["modes"] for r in results.values())]
    columns = modes + (["demos"] if demos is not None else [])
    lines = ["| level | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for level, r in results.items():
        cells = [_rate_cell(r["modes"].get(mode, {}).get("success", [])) for mode in modes]
        if demos is not None:
            cells.append(_rate_cell(demos.get(level, [])))
        lines.append(f"| {level} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def evaluate(args: argparse.Namespace) -> dict:
    """Runs the missing episodes of every (level, mode) and returns all results."""
    import torch

    from rapac_rl.envs.kinetix import make_kinetix_env

    from rapac_rl.experts.config import expert_config
    from rapac_rl.experts.episodes import episode_seed, run_episode
    from rapac_rl.experts.mppi import MPPIExpert

    torch.set_num_threads(1)
    path = args.out / "results.json"
    results = json.loads(path.read_text()) if path.exists() else {}
    overrides = {k: getattr(args, k) for k in ("samples", "horizon", "iterations", "from_state")
                 if getattr(args, k) is not None}
    for level in args.levels:
        config = expert_config(level, **overrides)
        entry = results.setdefault(level, {"config": config.to_dict(), "modes": {}})
        if entry["config"] != config.to_dict():
            raise SystemExit(f"{path} holds {level} with another expert config; use a new --out")
        env = make_kinetix_env(level, num_envs=1)
        expert = MPPIExpert(env, config)
        for mode in args.modes:
            delay, interval, committed = MODES[mode]
            runs = entry["modes"].setdefault(mode, {"success": [], "steps": [], "seconds": [], "timeline": TIMELINE})
            if len(runs["success"]) < args.episodes and runs.get("timeline", 1) != TIMELINE and delay == interval:
                raise SystemExit(f"{path} holds {level}'s {mode} episodes of timeline {runs.get('timeline', 1)}, "
                                 f"which differs from this one's ({TIMELINE}) at delay == interval; use a new --out")
            for episode in range(len(runs["success"]), args.episodes):
                start = time.perf_counter()
                outcome = run_episode(env, expert, episode_seed(args.seed, episode),
                                      delay=delay, interval=interval, committed=committed)
                runs["success"].append(outcome.success)
                runs["steps"].append(outcome.steps)
                runs["seconds"].append(round(time.perf_counter() - start, 2))
                write_json_atomic(path, results)
                done = len(runs["success"])
                if done % 10 == 0 or done == args.episodes:
                    rate = sum(runs["success"]) / done
                    print(f"{level} {mode}: {done}/{args.episodes} episodes, success "
                          f"{rate:.3f} ± {standard_error(rate, done):.3f}, "
                          f"{sum(runs['seconds']) / sum(runs['steps']) * 1e3:.0f} ms/step",
                          flush=True)
    return results


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.table:
        results = json.loads((args.out / "results.json").read_text())
    else:
        results = evaluate(args)
    results = {k: v for k, v in results.items() if k in args.levels or args.table}
    demos = demo_successes(results, args.demos) if args.demos else None
    print(markdown_table(results, demos=demos))


if __name__ == "__main__":
    main()
