"""Where one RoboMimic evaluation cell and one training step spend their time, and a cell's wall time before and after.

``profile``: one cell (a method at one delay) run in this process under ``cProfile``; the
table splits its time into robosuite's step (its Python OSC controller, MuJoCo's
``mj_step1``/``mj_step2``, the per-substep observable updates, the observation dict,
the reward and success checks), robosuite's reset, the torchrl env's own work (the
observation TensorDict, the success check), the policy (of which the transformer's
forward passes), the executor, and the rest (collector, batched env, transforms).
cProfile slows Python code more than MuJoCo's C, so the shares are those of a profiled run.

``compare``: the same cell, timed without the profiler, as ``python -m rapac_rl.eval``
ran it before (one process stepping ``--num-envs`` env copies in worker processes of
their own, torchrl's ``ParallelEnv``) and as it runs now (``--workers`` collector
processes, each stepping its copies in turn in-process, ``SerialEnv``), one after the
other in this run.

``train``: one optimizer step of the base (the diffusion transformer of each ``--sizes``) on the
task's demonstrations, split into drawing the batch from the replay buffer, the loss's
forward pass, the backward pass, the AdamW step and the EMA update, at a few batch sizes
and torch thread counts; with ``--base CHECKPOINT``, also the step of RAPAC-DP's pathway on
that base (its trainable parameters only, the pending slots drawn as in training).

    python benchmarks/robomimic_cost.py profile --task can --episodes 10
    python benchmarks/robomimic_cost.py compare --task can --episodes 50
    python benchmarks/robomimic_cost.py train --task can --demos data/robomimic/can.hdf5
    python benchmarks/robomimic_cost.py train --task square --demos data/robomimic/square.hdf5 \
        --sizes cpu,medium,paper --batch-sizes 128 --threads 1
    python benchmarks/robomimic_cost.py train --task can --demos data/robomimic/can.hdf5 \
        --base pretrained/robomimic_can/seed0/base/final.pt

``profile`` and ``compare`` need a base checkpoint under ``--checkpoints``
(``CHECKPOINTS/robomimic_<task>/seed0/base/final.pt``).
"""

from __future__ import annotations

import argparse
import cProfile
import functools
import itertools
import pstats
import time

#: (row, the functions whose cumulative times add up: "module:Qualified.name", or a built-in's profile name)
PROFILE_ROWS = [
    ("robosuite step", ["robosuite.environments.base:MujocoEnv.step"]),
    ("  OSC controller (per substep)", ["robosuite.environments.robot_env:RobotEnv._pre_action"]),
    ("  mj_step1 + mj_step2", ["<built-in method mujoco._functions.mj_step1>",
                               "<built-in method mujoco._functions.mj_step2>"]),
    ("  observables (per substep)", ["robosuite.environments.base:MujocoEnv._update_observables"]),
    ("  observation dict", ["robosuite.environments.base:MujocoEnv._get_observations"]),
    ("  reward, success (post-action)", ["robosuite.environments.base:MujocoEnv._post_action"]),
    ("robosuite reset", ["robosuite.environments.base:MujocoEnv.reset"]),
    ("env: observation TensorDict", ["rapac_rl.envs.robomimic.env:RobomimicEnv._output"]),
    ("env: success check", ["rapac_rl.envs.robomimic.env:RobomimicEnv.success"]),
    ("policy (ChunkActor)", ["rapac_rl.policies.chunk_actor:ChunkActor.forward"]),
    ("  transformer forward passes", ["rapac_rl.policies.dit:DiffusionTransformer.forward"]),
    ("executor (DelayedActionChunk)", ["rapac_rl.transforms.delayed_action_chunk:DelayedActionChunk._inv_call",
                                       "rapac_rl.transforms.delayed_action_chunk:DelayedActionChunk._step",
                                       "rapac_rl.transforms.delayed_action_chunk:DelayedActionChunk._reset"]),
]
#: rows that do not nest inside one another: the rest of the wall time is torchrl's
TOP_LEVEL = ("robosuite step", "robosuite reset", "env: observation TensorDict", "env: success check",
             "policy (ChunkActor)", "executor (DelayedActionChunk)")


def profile_key(target: str) -> tuple:
    """cProfile's key of a function named ``"module:Qualified.name"`` (or of a built-in, by its name)."""
    if target.startswith("<built-in"):
        return ("~", 0, target)
    import importlib

    module, _, qualname = target.partition(":")
    obj = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    code = obj.__code__
    return (code.co_filename, code.co_firstlineno, code.co_name)


def run_cell(args, workers: int, num_envs: int, parallel: bool, progress: bool = False) -> tuple[float, list]:
    """Seconds and episode records of one cell."""
    from rapac_rl.cli.eval import delayed_env
    from rapac_rl.methods import MethodContext, methods_for
    from rapac_rl.profiles import profile
    from rapac_rl.rollouts import collect_episodes

    task = f"robomimic/{args.task}"
    horizon, execute = profile(task).horizon, profile(task).execute
    built = methods_for(task)[args.method].build(MethodContext(task, 0, horizon, execute, args.checkpoints, 1.0))
    create_env = functools.partial(delayed_env, task, num_envs, 0.0, horizon, execute, args.delay,
                                   built.alignment, built.corrector, parallel=parallel)
    start = time.perf_counter()
    records = collect_episodes(create_env, built.actor, args.episodes, num_workers=workers, progress=progress)
    return time.perf_counter() - start, records


def summary(records: list) -> str:
    rate = sum(bool(r.success) for r in records) / len(records)
    return f"success {rate:.2f}, mean length {sum(r.length for r in records) / len(records):.0f} steps"


def profile(args) -> None:
    import torch

    torch.set_num_threads(1)
    profiler = cProfile.Profile()
    profiler.enable()
    seconds, records = run_cell(args, 1, args.num_envs, parallel=False, progress=True)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    cumulative = {row: sum(stats[key][3] for key in map(profile_key, targets) if key in stats)
                  for row, targets in PROFILE_ROWS}
    steps = sum(r.length for r in records)
    print(f"robomimic/{args.task} {args.method} d={args.delay}: {len(records)} episodes, {steps} control steps kept, "
          f"{args.num_envs} copies in this process, {seconds:.1f} s under cProfile ({summary(records)})")
    print(f"{'part':34s} {'seconds':>8s} {'share':>6s}")
    for row, _ in PROFILE_ROWS:
        print(f"{row:34s} {cumulative[row]:8.1f} {cumulative[row] / seconds:6.1%}")
    rest = seconds - sum(cumulative[row] for row in TOP_LEVEL)
    print(f"{'rest (collector, batched env, transforms)':34s} {rest:8.1f} {rest / seconds:6.1%}")


def compare(args) -> None:
    before, old = run_cell(args, 1, 5, parallel=True)
    print(f"before: 1 process, 5 copies in ParallelEnv workers: {before:6.1f} s ({summary(old)})", flush=True)
    after, new = run_cell(args, args.workers, args.num_envs, parallel=False)
    print(f"after:  {args.workers} collector workers x {args.num_envs} copies in SerialEnv: {after:6.1f} s "
          f"({summary(new)})")
    print(f"speed-up {before / after:.2f}x; {args.episodes} episodes per cell")


def train_setup(args, kind: str, size: str, demos, batch_size: int, generator):
    """(job, config) of the timed step, built as ``python -m rapac_rl.train`` builds it: the
    base's at ``size``, or RAPAC-DP's pathway on ``--base``, with the task profile's recipe at ``batch_size``."""
    from rapac_rl.cli.train import build_parser, resolve_config
    from rapac_rl.methods import trainings

    argv = ["base" if kind == "base" else "rapac", "--task", f"robomimic/{args.task}", "--demos", args.demos,
            "--out", "unused", "--batch-size", str(batch_size)]
    argv += ["--base", args.base] if kind == "pathway" else ["--size", size]
    config = resolve_config(build_parser().parse_args(argv))
    return trainings()[config.method].job(config, demos, generator), config


def train(args) -> None:
    import torch

    from rapac_rl.data.task_demos import load_task_demos
    from rapac_rl.policies.ema import EMA

    demos, _ = load_task_demos(args.demos)
    kinds = [("base", size) for size in args.sizes] + ([] if args.base is None else [("pathway", "-")])
    print(f"robomimic/{args.task}: base = a fresh base of the size, pathway = RAPAC-DP's on {args.base}; "
          f"{demos.shape[0]:,} demo steps; seconds per step, median of {args.steps}")
    columns = ("sample", "forward", "backward", "AdamW", "EMA")
    print(f"{'kind':>8s}{'size':>8s}{'threads':>8s}{'batch':>8s}" + "".join(f"{name:>9s}" for name in (*columns, "step")))
    for (kind, size), threads, batch_size in itertools.product(kinds, args.threads, args.batch_sizes):
        torch.set_num_threads(threads)
        generator = torch.Generator().manual_seed(0)
        job, config = train_setup(args, kind, size, demos, batch_size, generator)
        optimizer = torch.optim.AdamW(job.params, lr=config.lr, weight_decay=config.weight_decay)
        ema = EMA(job.params)
        parts = {name: [] for name in columns}
        for step in range(args.steps + 2):
            clock = [time.perf_counter()]
            batch = job.buffer.sample()
            clock.append(time.perf_counter())
            loss = job.loss(batch)
            clock.append(time.perf_counter())
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            clock.append(time.perf_counter())
            optimizer.step()
            clock.append(time.perf_counter())
            ema.update()
            clock.append(time.perf_counter())
            if step >= 2:  # the first steps warm the allocator up
                for name, start, end in zip(parts, clock, clock[1:]):
                    parts[name].append(end - start)
        median = {name: sorted(t)[len(t) // 2] for name, t in parts.items()}
        print(f"{kind:>8s}{size:>8s}{threads:8d}{batch_size:8d}" + "".join(f"{median[n]:9.3f}" for n in columns)
              + f"{sum(median.values()):9.3f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(prog="python benchmarks/robomimic_cost.py",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=("profile", "compare", "train"))
    parser.add_argument("--task", default="can", choices=("can", "square", "transport"))
    parser.add_argument("--method", default="naive", help="a learned method of python -m rapac_rl.eval (default: naive)")
    parser.add_argument("--delay", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--num-envs", type=int, default=5, help="env copies per process (default: %(default)s)")
    parser.add_argument("--workers", type=int, default=2, help="compare: collector processes after (default: %(default)s)")
    parser.add_argument("--checkpoints", default="checkpoints")
    parser.add_argument("--demos", help="train: the task's demonstrations (HDF5)")
    parser.add_argument("--base", help="train: also time RAPAC-DP's pathway step on this base checkpoint")
    parser.add_argument("--steps", type=int, default=10, help="train: timed steps per setting (default: %(default)s)")
    parser.add_argument("--sizes", type=lambda t: t.split(","), default=["cpu"],
                        help="train: the bases' sizes, comma-separated (default: cpu)")
    parser.add_argument("--batch-sizes", type=lambda t: [int(b) for b in t.split(",")], default=[128, 256],
                        help="train: comma-separated (default: 128,256)")
    parser.add_argument("--threads", type=lambda t: [int(b) for b in t.split(",")], default=[1, 2],
                        help="train: torch thread counts, comma-separated (default: 1,2)")
    args = parser.parse_args()
    from pathlib import Path

    args.checkpoints = Path(args.checkpoints)
    if args.mode == "train" and not args.demos:
        parser.error("train needs --demos")
    from rapac_rl.policies import DIT_SIZES

    unknown = [size for size in args.sizes if size not in DIT_SIZES]
    if unknown:
        parser.error(f"--sizes {','.join(unknown)}: no such diffusion-transformer size; known: {', '.join(DIT_SIZES)}")
    {"profile": profile, "compare": compare, "train": train}[args.mode](args)


if __name__ == "__main__":
    main()
