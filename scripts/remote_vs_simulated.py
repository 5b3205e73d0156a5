"""Served against simulated: replays each served cell's measured round trips with ``TraceDelay``.

    python scripts/remote_vs_simulated.py results/remote/fixed30ms [results/remote/pareto80ms ...]

For every record of ``SETTING/served/results.json`` (written by ``python -m rapac_rl.eval
--remote ... --out SETTING/served``) it runs the same method, task, seed and episode count
in simulation, with the executor's delays drawn per request from that cell's own trace
(``SETTING/served/traces/...``; delays past ``max_delay = K`` are clipped there, where the
real run starved instead), into ``SETTING/simulated/results.json`` (resumable), then prints
real and simulated success side by side with their binomial standard errors.
"""

from __future__ import annotations

import argparse
import functools
import math
from pathlib import Path

from rapac_rl.cli.eval import delayed_env
from rapac_rl.methods import MethodContext, checkpoint_path, methods_for
from rapac_rl.policies.checkpoint import file_hash, loaded_files
from rapac_rl.remote.trace import trace_delay
from rapac_rl.results import IDENTITY, PROTOCOL, ResultStore, identity_field
from rapac_rl.rollouts import collect_episodes, success_rate


def simulate(record: dict, checkpoints: Path, store: ResultStore, num_envs: int) -> dict:
    task, name, seed = record["task"], record["method"], record["seed"]
    method = methods_for(task)[name]
    ctx = MethodContext(task, seed, record["horizon"], record["execute"], checkpoints, record["noise_scale"])
    path = checkpoint_path(ctx, method.folder)
    cell = {k: identity_field(record, k) for k in IDENTITY} | {
        "num_envs": num_envs, "workers": 1, "protocol": PROTOCOL, "remote": None, "control_hz": None,
        "checkpoints": {str(f): file_hash(f) for f in loaded_files(path, task=task)}, "checkpoint": str(path),
    }
    found = store.find(cell)
    if found is not None:
        return found
    built = method.build(ctx)
    if built.corrector is not None:
        raise SystemExit(f"error: {name} runs a transform before the executor; this comparison covers naive and rapac")
    delay = trace_delay(record["trace"], max_delay=record["execute"])
    create_env = functools.partial(delayed_env, task, num_envs, record["action_noise"], record["horizon"],
                                   record["execute"], delay, built.alignment)
    records = collect_episodes(create_env, built.actor, record["episodes"], seed=seed,
                               description=f"{task} {name} simulated with {record['trace']}")
    rate, se = success_rate(records)
    delays = [d for r in records for d in r.delays[1:]]
    out = cell | {"success_rate": rate, "success_se": se, "starved_steps": sum(r.starved_steps for r in records),
                  "trace": record["trace"], "simulated_delays": {str(d): delays.count(d) for d in sorted(set(delays))}}
    store.add(out)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("settings", type=Path, nargs="+", help="folders with a served/ evaluation")
    parser.add_argument("--checkpoints", type=Path, default=Path("pretrained"),
                        help="where the served checkpoints lie locally (default: %(default)s)")
    parser.add_argument("--num-envs", type=int, default=10, help="env copies of the simulation (default: %(default)s)")
    args = parser.parse_args()
    rows = []
    for setting in args.settings:
        served = ResultStore(setting / "served" / "results.json")
        if not served.records:
            raise SystemExit(f"error: {served.path} has no records; run python -m rapac_rl.eval --remote first")
        store = ResultStore(setting / "simulated" / "results.json")
        for record in sorted(served.records, key=lambda r: (r["method"], r["delay"])):
            rows.append((setting.name, record, simulate(record, args.checkpoints, store, args.num_envs)))
    header = (f"{'setting':16} {'method':7} {'exp. d':>6} {'measured delays (steps: requests)':36} "
              f"{'late':>4} {'lost':>4} {'served':>14} {'simulated':>14}")
    print(header)
    for setting, real, sim in rows:
        measured = " ".join(f"{d}:{n}" for d, n in real["measured_delays"].items())
        print(f"{setting:16} {real['method']:7} {real['delay']:>6} {measured:36} {real['late_requests']:>4} "
              f"{real['lost_requests']:>4} {real['success_rate']:>7.3f}+-{real['success_se']:.3f} "
              f"{sim['success_rate']:>7.3f}+-{sim['success_se']:.3f}")
    worst = max(abs(r["success_rate"] - s["success_rate"]) / math.hypot(r["success_se"], s["success_se"], 1e-9)
                for _, r, s in rows)
    print(f"success: mean +- binomial standard error; largest served-simulated gap: {worst:.1f} standard errors")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
