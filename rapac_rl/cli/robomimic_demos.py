"""RoboMimic demonstrations (``python -m rapac_rl.demos robomimic/<task>``): scripted-expert
demos in robomimic's HDF5 layout.

Episode ``k`` (counting kept and dropped ones) is seeded with ``seed + k``; the file keeps
the next ``k`` in ``data.attrs["next_episode"]``, so rerunning the same command appends
the missing demos after an interruption. Only successful episodes are kept unless
``--keep-failures`` is given. See :mod:`rapac_rl.data.robomimic_hdf5` for the layout.
``--save-record`` also writes the file's action record (each demo's seed and actions,
:mod:`rapac_rl.envs.robomimic.action_record`), and ``--from-record`` rebuilds the file
from one by replaying it, bit for bit, instead of running the expert; a ``<task>_abs`` task's
file comes from its delta task's record that way, with the replay's absolute actions
(:mod:`rapac_rl.envs.robomimic.absolute_actions`).

Example:
    python -m rapac_rl.demos robomimic/can --episodes 200 --out demos/can.hdf5
    python -m rapac_rl.demos robomimic/square_abs --out data/robomimic/square_abs.hdf5 \\
        --from-record demo_records/robomimic/square.npz

(``python -m rapac_rl.envs.robomimic.record --task can ...`` is the same command.)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rapac_rl.arguments import fail
from rapac_rl.profiles import ROBOMIMIC


def record(task: str, episodes: int, out: str | Path, seed: int = 0,
           keep_failures: bool = False, max_attempts: int | None = None,
           progress: bool = True) -> int:
    """Appends expert demos to ``out`` until it holds ``episodes``; returns the count.

    Stops early after ``max_attempts`` episodes in total (default ``4 * episodes``).
    """
    import torch

    from rapac_rl.envs.robomimic import RobomimicEnv
    from rapac_rl.data.robomimic_hdf5 import DemoWriter
    from rapac_rl.envs.robomimic.action_record import episode_steps, write_run_attrs
    from rapac_rl.experts.robomimic import make_expert, run_episode
    from rapac_rl.progress import progress_bar

    torch.set_num_threads(1)
    env = RobomimicEnv(task, seed=seed, terminate_on_success=False, return_state=True)
    expert = make_expert(env)
    obs_keys = [key for key, _ in env.task_spec.obs_keys]
    max_attempts = max_attempts or 4 * episodes
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    with DemoWriter(out, env.env_args) as writer:
        k = int(writer.data.attrs.get("next_episode", 0))
        recorded = {key: writer.data.attrs[key] for key in ("task", "seed") if key in writer.data.attrs}
        if len(writer) and recorded != {"task": task, "seed": seed}:
            raise fail(f"{out} holds demos of {recorded or 'an unnamed run'}, not task {task!r} with "
                             f"--seed {seed}; use another --out")
        write_run_attrs(writer, task, seed, k)
        bar = progress_bar(episodes, f"{task} demos", initial=len(writer), disable=not progress)
        while len(writer) < episodes and k < max_attempts:
            ep = run_episode(env, expert, seed=seed + k)
            if ep.success or keep_failures:
                writer.add(episode_steps(ep.rollout, obs_keys),
                           model_file=env.suite_env.sim.model.get_xml(),
                           seed=seed + k, success=ep.success)
                bar.update(1)
            k += 1
            write_run_attrs(writer, task, seed, k)
        bar.close()
        return len(writer)


def record_robomimic(args: argparse.Namespace) -> None:
    """Records (or with ``--from-record`` replays) the demos ``args`` (:func:`rapac_rl.cli.demos.parse_args`) ask for."""
    from rapac_rl.envs.robomimic.tasks import TASK_SPECS, TASKS

    task = args.task.partition("/")[2]
    if task not in TASKS:
        raise fail(f"unknown robomimic task {task!r}; expected one of {', '.join(TASKS)}")
    spec = TASK_SPECS[task]
    if args.from_record:
        from rapac_rl.envs.robomimic.action_record import load_action_record, replay_action_record

        _, meta = load_action_record(args.from_record)
        if meta["task"] != spec.delta_task:
            replays = f" (whose record {task!r} replays with absolute actions)" if spec.absolute else ""
            raise fail(f"{args.from_record} records {meta['task']!r}, not {spec.delta_task!r}{replays}")
        try:
            n = replay_action_record(args.from_record, args.out, workers=args.workers, first=args.episodes,
                                     absolute=spec.absolute)
        except RuntimeError as error:
            raise fail(str(error)) from None
    elif spec.absolute:
        raise fail(f"the scripted experts act in delta actions: record robomimic/{spec.delta_task} with "
                   f"--save-record, then replay that record into robomimic/{task} with --from-record")
    else:
        n = record(task, args.episodes or ROBOMIMIC.demos.episodes, args.out, args.seed or 0,
                   bool(args.keep_failures), args.max_attempts)
    if args.save_record:
        from rapac_rl.envs.robomimic.action_record import save_action_record

        print(f"action record: {save_action_record(args.out, args.save_record)}")
    print(f"{args.out}: {n} demos")
