"""Kinetix demonstrations (``python -m rapac_rl.demos kinetix/<level>``): MPPI expert episodes
in a memory-mapped TensorDict folder.

Episodes are written in chunks (``--chunk`` episodes each); ``metadata.json`` is replaced
atomically after every chunk and lists the finished episodes, so running the same command
again after an interruption continues with the next unfinished episodes, with the same
per-episode seeds. Load the result with :func:`rapac_rl.data.load_demos`. The format is
described in :mod:`rapac_rl.data.demos`.

The expert costs minutes to hours per level, so a finished folder can be kept as an
action record (:mod:`rapac_rl.data.demo_records`, about 24 bytes per step) and rebuilt
from it in seconds, bit for bit, with every episode's length and outcome checked:

    python -m rapac_rl.demos kinetix/trampoline --episodes 200 --out data/demos/trampoline \
        --save-record demo_records/kinetix/trampoline.npz
    python -m rapac_rl.demos kinetix/trampoline --out data/demos/trampoline \
        --from-record demo_records/kinetix/trampoline.npz

Episodes the record lacks (``--episodes`` above its count) are recorded by the expert. The
executed actions carry the Kinetix profile's action noise (:data:`rapac_rl.profiles.KINETIX`),
or ``--action-noise``'s: a larger noise records the expert's planned actions from the states
the noise pushes it to (DART-style demonstrations), at the same planning cost.

``--replan-every K`` records an expert that plans every K steps and runs each plan's first
K actions open loop (delay 0), so that every K-step stretch of a demonstration is one
coherent plan, as a chunk policy's is; K is kept in the metadata's expert entry. A replay
serves the executed actions one by one whatever K was.

``--dagger CHECKPOINT`` records DAgger episodes instead (:mod:`rapac_rl.experts.dagger`): the
base checkpoint's chunks run delay-free (H, K and the noise scale of the Kinetix profile) and the
expert labels every state they reach; the labels are the folder's ``planned_action``, and the
checkpoint's hash is kept in the metadata. Give such a run its own ``--seed`` (it draws the
action noise, the planner's samples and the learner's; a level's initial state is fixed), and
train on both:

    python -m rapac_rl.demos kinetix/car_launch --dagger pretrained/kinetix_car_launch/seed0/base/final.pt \
        --seed 1 --episodes 100 --out data/dagger/car_launch --save-record results/kinetix_dagger/car_launch.npz
    python -m rapac_rl.train base --task kinetix/car_launch --demos data/demos/car_launch,data/dagger/car_launch \
        --action-key planned_action --out checkpoints/dagger/kinetix_car_launch/seed0/base

``--teacher CHECKPOINT`` records a trained base's own episodes instead
(:mod:`rapac_rl.experts.teacher`): sampled from zero noise (``--teacher-noise-scale``) with a new
chunk at every step (``--teacher-execute``), it is a function of the observation, so every label
of its demonstrations is one the state determines. Its path, hash and settings are the
metadata's expert entry, so the record replays without it:

    python -m rapac_rl.demos kinetix/grasp_easy --teacher pretrained/kinetix_grasp_easy/teacher/final.pt \
        --episodes 200 --out data/teacher/grasp_easy --save-record demo_records/kinetix_teacher/grasp_easy.npz
    python -m rapac_rl.train base --task kinetix/grasp_easy --demos data/teacher/grasp_easy \
        --action-key planned_action --out checkpoints/teacher/kinetix_grasp_easy/seed0/base
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rapac_rl.arguments import fail
from rapac_rl.profiles import KINETIX

DEFAULT_CHUNK = 10
"""Episodes per stored chunk."""


def record_episodes(level: str, overrides: dict, seed: int, episodes: list[int], progress=None,
                    replay: dict | None = None, action_noise: float = KINETIX.action_noise,
                    replan_every: int = 1, labels: dict | None = None,
                    learner: str | None = None, teacher: dict | None = None) -> dict[int, dict]:
    """Runs the expert on ``episodes`` (ids) of ``level``; returns id -> per-step records.

    Episodes in ``replay`` (id -> the actions the env is given [steps, 6]) are replayed, not
    planned; with ``labels`` (a DAgger record's: id -> the expert's labels) those become the
    replayed episode's ``planned_action`` and the replayed actions its ``given_action``.
    ``action_noise`` is the std of the noise on every executed action; the expert plans every
    ``replan_every`` steps and runs each plan's first ``replan_every`` actions. With ``learner``
    (a base checkpoint) the episodes not replayed are DAgger episodes of that base; with
    ``teacher`` (the metadata's teacher entry) they are that base's own episodes.
    """
    import torch

    from rapac_rl.data.demo_records import RecordedActions
    from rapac_rl.envs.kinetix import make_kinetix_env
    from rapac_rl.experts import MPPIExpert, expert_config
    from rapac_rl.experts.dagger import run_dagger_episode
    from rapac_rl.experts.episodes import episode_seed, run_episode
    from rapac_rl.experts.teacher import run_teacher_episode

    torch.set_num_threads(1)
    replay = replay or {}
    env = make_kinetix_env(level, num_envs=1, action_noise=action_noise)
    expert = actor = None
    out = {}
    for episode in episodes:
        if episode in replay:
            out[episode] = run_episode(env, RecordedActions(replay[episode]), episode_seed(seed, episode),
                                       record=True).records
            if labels is not None:
                out[episode]["given_action"] = out[episode]["planned_action"]
                out[episode]["planned_action"] = labels[episode]
        elif teacher is not None:
            actor = actor or base_actor(teacher["checkpoint"], level, teacher["noise_scale"])
            out[episode] = run_teacher_episode(env, actor, episode_seed(seed, episode),
                                               execute=teacher["execute"]).records
        else:
            expert = expert or MPPIExpert(env, expert_config(level, **overrides))
            if learner is None:
                out[episode] = run_episode(env, expert, episode_seed(seed, episode), interval=replan_every,
                                           record=True).records
            else:
                actor = actor or base_actor(learner, level, KINETIX.noise_scale)
                out[episode] = run_dagger_episode(env, expert, actor, episode_seed(seed, episode),
                                                  execute=KINETIX.execute).records
        if progress is not None:
            progress(out[episode])
    return out


def base_actor(checkpoint: str, level: str, noise_scale: float):
    """The base checkpoint's actor as a DAgger or teacher episode runs it: its own generator."""
    import torch

    from rapac_rl.methods.registry import load_actor

    return load_actor(checkpoint, task=f"kinetix/{level}", generator=torch.Generator(), noise_scale=noise_scale)


def check_base(checkpoint: Path, level: str, option: str) -> dict:
    """The metadata entry of ``option``'s checkpoint (path and SHA-256), after checking it is a base of ``level``."""
    from rapac_rl.policies.checkpoint import CheckpointError, file_hash, read_checkpoint

    try:
        kind = read_checkpoint(checkpoint, task=f"kinetix/{level}")["kind"]
    except (OSError, CheckpointError) as error:
        raise fail(f"{option} {checkpoint}: {error}") from None
    if kind != "base":
        raise fail(f"{option} {checkpoint} is a {kind!r} checkpoint: {option} runs a base policy")
    return {"checkpoint": str(checkpoint), "sha256": file_hash(checkpoint)}


def teacher_entry(args: argparse.Namespace, level: str) -> dict | None:
    """The metadata's expert entry of a ``--teacher`` run (None without one), after checking the teacher options."""
    if args.teacher is None:
        given = [o for o in ("teacher_noise_scale", "teacher_execute") if getattr(args, o) is not None]
        if given:
            raise fail(f"--{given[0].replace('_', '-')} applies to --teacher runs only")
        return None
    given = [o for o in ("samples", "horizon", "iterations", "from_state", "replan_every", "dagger")
             if getattr(args, o) is not None]
    if given:
        raise fail(f"--teacher records a base's own episodes; it does not combine with --{given[0].replace('_', '-')}")
    return {"name": "teacher", **check_base(args.teacher, level, "--teacher"),
            "noise_scale": 0.0 if args.teacher_noise_scale is None else args.teacher_noise_scale,
            "execute": args.teacher_execute or 1}


def _check_replayed(records: dict[int, dict], recorded: dict) -> None:
    for episode, rec in records.items():
        want = (recorded["episode_steps"][str(episode)], recorded["episode_success"][str(episode)])
        got = (len(rec["reward"]), bool(rec["success"][-1]))
        if got != want:
            raise fail(f"replayed episode {episode} ran {got[0]} steps, success {got[1]}; "
                             f"the record says {want[0]} steps, success {want[1]}: the env or its "
                             "seeding changed since the record was made")


def record_kinetix(args: argparse.Namespace) -> None:
    """Records (or replays) the episodes ``args`` (:func:`rapac_rl.cli.demos.parse_args`) ask for."""
    from concurrent.futures import ProcessPoolExecutor

    from rapac_rl.data.demo_records import load_record, load_record_labels, record_metadata, save_record
    from rapac_rl.data.demos import add_chunk, finished_episodes, new_metadata, read_metadata
    from rapac_rl.envs.kinetix import LEVELS
    from rapac_rl.envs.kinetix.env import MAX_STEPS
    from rapac_rl.experts import expert_config
    from rapac_rl.progress import progress_bar

    level = args.task.partition("/")[2]
    if level not in LEVELS:
        raise fail(f"unknown level {level!r}; expected one of {LEVELS}")
    overrides = {k: getattr(args, k) for k in ("samples", "horizon", "iterations", "from_state") if getattr(args, k)}
    expert = teacher_entry(args, level) or {"name": "mppi", "config": expert_config(level, **overrides).to_dict()}
    if (args.replan_every or 1) > 1:  # left out at 1, so that older records' experts still compare equal
        expert["replan_every"] = args.replan_every
    if args.dagger is not None and (args.replan_every or 1) > 1:
        raise fail(f"--dagger labels every state; it does not combine with --replan-every {args.replan_every}")
    learner = None if args.dagger is None else check_base(args.dagger, level, "--dagger")
    replay, recorded, labels = {}, None, None
    if args.from_record:
        replay, recorded = load_record(args.from_record)
        labels = load_record_labels(args.from_record)
        if recorded["level"] != level:
            raise fail(f"{args.from_record} records {recorded['level']}, not {level}")
        if args.seed is not None and args.seed != recorded["seed"]:
            raise fail(f"{args.from_record} records run seed {recorded['seed']}, not --seed {args.seed}")
        if args.action_noise is not None and args.action_noise != recorded["action_noise"]:
            raise fail(f"{args.from_record} records action noise {recorded['action_noise']}, not "
                       f"--action-noise {args.action_noise}")
        fresh = record_metadata(recorded)
    else:
        noise = KINETIX.action_noise if args.action_noise is None else args.action_noise
        fresh = new_metadata(level, args.seed or 0, KINETIX.demos.episodes, expert,
                             action_noise=noise, max_steps=MAX_STEPS, **({"learner": learner} if learner else {}))
    episodes = args.episodes or (len(replay) if replay else KINETIX.demos.episodes)
    args.out.mkdir(parents=True, exist_ok=True)
    meta = read_metadata(args.out) or fresh
    run = ("level", "seed", "expert", "learner", "action_noise")
    if [meta.get(k) for k in run] != [fresh.get(k) for k in run]:
        raise fail(f"{args.out} holds demonstrations of another level, seed, expert, DAgger learner or action "
                   f"noise than {args.from_record or 'this command'}")
    meta["episodes_requested"] = episodes
    done = finished_episodes(meta)
    todo = [e for e in range(episodes) if e not in done]
    unrecorded = [e for e in todo if e not in replay]
    if meta["expert"] != expert and unrecorded:
        raise fail(f"episodes {unrecorded[:5]}... are not in "
                   f"{args.from_record}, and its expert differs from this version's")
    if meta.get("learner") is not None and unrecorded and meta["learner"]["sha256"] != (learner or {}).get("sha256"):
        raise fail(f"episodes {unrecorded[:5]}... are not in {args.from_record}: recording them needs --dagger "
                   f"with the record's learner {meta['learner']['checkpoint']} (SHA-256 {meta['learner']['sha256'][:12]})")
    learner_path = None if learner is None else learner["checkpoint"]
    chunk = args.chunk or DEFAULT_CHUNK
    replan_every = meta["expert"].get("replan_every", 1)
    teacher = meta["expert"] if meta["expert"].get("name") == "teacher" else None  # the folder's, also when replaying
    chunks = [todo[i:i + chunk] for i in range(0, len(todo), chunk)]
    bar = progress_bar(episodes, level, initial=len(done))

    def finish(records: dict[int, dict]) -> None:
        nonlocal meta
        if recorded is not None:
            _check_replayed({e: r for e, r in records.items() if e in replay}, recorded)
        meta = add_chunk(args.out, meta, records)
        bar.set_postfix(success=f"{meta['success_rate']:.3f}")

    if args.workers <= 1:
        for part in chunks:
            finish(record_episodes(level, overrides, meta["seed"], part, progress=lambda _: bar.update(1),
                                   replay=replay, action_noise=meta["action_noise"], replan_every=replan_every,
                                   labels=labels, learner=learner_path, teacher=teacher))
    else:
        with ProcessPoolExecutor(args.workers) as pool:
            jobs = [pool.submit(record_episodes, level, overrides, meta["seed"], c, None,
                                {e: replay[e] for e in c if e in replay}, meta["action_noise"], replan_every,
                                None if labels is None else {e: labels[e] for e in c if e in labels}, learner_path,
                                teacher)
                    for c in chunks]
            for job in jobs:  # in order, so chunks are listed by episode id
                records = job.result()
                bar.update(len(records))
                finish(records)
    bar.close()
    print(f"{meta['episodes']} episodes, {meta['steps']} steps, success rate "
          f"{meta['success_rate']:.3f} -> {args.out}")
    if args.save_record:
        print(f"action record -> {save_record(args.out, args.save_record)}")
