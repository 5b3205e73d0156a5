"""Delay-free success rate of a scripted expert, written to JSON and resumable.

Episode ``i`` is seeded with ``seed + i``, so a rerun with the same ``--out`` skips the
episodes already in ``<out>/<task>.json`` and gives the same figures as one long run.

Example:
    python -m rapac_rl.cli.robomimic_expert_eval --task can --episodes 200 \\
        --out results/robomimic_experts/
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

from rapac_rl.atomic_files import write_json_atomic
from rapac_rl.results import standard_error


def summarise(records: list[dict]) -> dict:
    """Success rate, its standard error, mean length and the stages failures ended in."""
    n = len(records)
    p = sum(r["success"] for r in records) / n if n else 0.0
    failed = Counter(r.get("final_stage", r["stages"][-1]) for r in records if not r["success"])
    return dict(episodes=n, success_rate=p, stderr=standard_error(p, n) if n else 0.0,
                mean_length=sum(r["length"] for r in records) / n if n else 0.0,
                failures_by_final_stage=dict(failed))


def evaluate(task: str, episodes: int, out: Path, seed: int = 0) -> dict:
    """Runs the missing episodes of ``task`` and returns the summary (also in the JSON)."""
    import torch

    from rapac_rl.envs.robomimic import RobomimicEnv
    from rapac_rl.experts.robomimic import make_expert, run_episode
    from rapac_rl.progress import progress_bar

    torch.set_num_threads(1)
    path = out / f"{task}.json"
    records = json.loads(path.read_text())["episodes"] if path.exists() else []
    env = RobomimicEnv(task, seed=seed, terminate_on_success=False)
    expert = make_expert(env)
    out.mkdir(parents=True, exist_ok=True)
    bar = progress_bar(episodes, task, initial=len(records))
    for i in range(len(records), episodes):
        ep = run_episode(env, expert, seed=seed + i)
        records.append(dict(episode=i, seed=seed + i, success=ep.success, length=ep.length,
                            final_stage=ep.final_stage, stages=ep.stages))
        summary = summarise(records)
        write_json_atomic(path, dict(task=task, seed=seed, summary=summary, episodes=records))
        bar.update(1)
    bar.close()
    return summarise(records[:episodes])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rapac_rl.cli.robomimic_expert_eval", description=__doc__.split("\n")[0])
    parser.add_argument("--task", required=True, choices=("can", "square", "transport"))
    parser.add_argument("--episodes", type=int, default=200, help="episodes to run (default: 200)")
    parser.add_argument("--seed", type=int, default=0, help="episode i uses seed + i (default: 0)")
    parser.add_argument("--out", type=Path, default=Path("results/robomimic_experts"),
                        help="folder for <task>.json (default: results/robomimic_experts)")
    args = parser.parse_args(argv)
    print(json.dumps(evaluate(args.task, args.episodes, args.out, args.seed), indent=1))


if __name__ == "__main__":
    main()
