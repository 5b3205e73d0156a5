"""Action records: a RoboMimic demonstration file kept as each demo's seed and actions.

robosuite's stepping is deterministic: a demo is fixed by the env's construction seed
(Transport's hammer geometry), the episode's seed (object placement) and the actions it
was given, and replaying them reproduces the recorded MuJoCo states bit for bit (checked
on Can, Square and Transport; ``tests/test_robomimic_action_record.py``). A record keeps just
that, about 28 bytes per step for one arm, in one ``.npz`` (``action`` [T, A] float32,
``seed``, ``steps`` [E] int64, ``state_sha256`` [E]: a digest of each demo's ``states``,
``success`` [E] bool, ``metadata``: task, construction seed, versions, as JSON), small
enough to commit and loaded without pickle. :func:`replay_action_record` rebuilds the
HDF5 file and stops, naming the demo, where a replayed demo's states differ from the
record's digest (another robosuite or MuJoCo build, say).

Example:
    python -m rapac_rl.envs.robomimic.record --task can --episodes 200 --out data/robomimic/can.hdf5 \\
        --save-record demo_records/robomimic/can.npz
    python -m rapac_rl.envs.robomimic.record --task can --out data/robomimic/can.hdf5 \\
        --from-record demo_records/robomimic/can.npz --workers 2
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from rapac_rl.atomic_files import atomic_write
from rapac_rl.data.robomimic_hdf5 import DemoWriter, demo_index
from rapac_rl.data.robomimic_low_dim import absolute_task

from .tasks import TASK_SPECS


def episode_steps(rollout, obs_keys: list[str]) -> dict:
    """The :class:`~rapac_rl.data.robomimic_hdf5.DemoWriter` arrays of a ``return_state`` rollout ``[T]`` of a RobomimicEnv."""
    return dict(
        obs={key: rollout[key].numpy() for key in obs_keys},
        next_obs={key: rollout["next", key].numpy() for key in obs_keys},
        actions=rollout["action"].numpy().astype("float64"),
        rewards=rollout["next", "reward"][..., 0].numpy().astype("float64"),
        states=rollout["sim_state"].numpy(),
    )


def state_digest(states: np.ndarray) -> str:
    """The sha256 of a demo's float64 ``states`` [T, S], as the record stores it."""
    return hashlib.sha256(np.ascontiguousarray(states, dtype=np.float64).tobytes()).hexdigest()


def save_action_record(hdf5: str | Path, path: str | Path) -> Path:
    """Writes the action record of the recorder's HDF5 file ``hdf5`` to ``path`` (atomically); returns it."""
    with h5py.File(hdf5, "r") as f:
        data = f["data"]
        if "seed" not in data.attrs or "task" not in data.attrs:
            raise ValueError(f"{hdf5} does not say which task and construction seed it was recorded "
                             "with (data.attrs 'task', 'seed'): only files of "
                             "python -m rapac_rl.envs.robomimic.record can be kept as action records")
        if TASK_SPECS[str(data.attrs["task"])].absolute:
            raise ValueError(f"{hdf5} holds {data.attrs['task']!r}'s absolute actions, replayed from a delta "
                             "task's record: keep that record, not this file's")
        names = sorted((n for n in data if "num_samples" in data[n].attrs), key=demo_index)
        actions = [data[n]["actions"][:] for n in names]
        for name, a in zip(names, actions):
            if not np.array_equal(a.astype(np.float32).astype(np.float64), a):
                raise ValueError(f"{hdf5}: {name}'s actions are not float32 values; the record would not replay it")
        meta = {"task": str(data.attrs["task"]), "seed": int(data.attrs["seed"]),
                "next_episode": int(data.attrs.get("next_episode", len(names))),
                "versions": json.loads(data.attrs.get("versions", "{}"))}
        record = dict(
            action=np.concatenate(actions).astype(np.float32),
            seed=np.array([int(data[n].attrs["seed"]) for n in names], dtype=np.int64),
            steps=np.array([len(a) for a in actions], dtype=np.int64),
            success=np.array([bool(data[n].attrs.get("success", True)) for n in names]),
            state_sha256=np.array([state_digest(data[n]["states"][:]) for n in names]),
            metadata=np.array(json.dumps(meta, sort_keys=True)),
        )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as tmp:
        np.savez_compressed(tmp, **record)
    return path


def load_action_record(path: str | Path) -> tuple[list[dict[str, Any]], dict]:
    """The record's demos in order (``seed``, ``actions``, ``success``, ``state_sha256``) and its metadata."""
    with np.load(path, allow_pickle=False) as f:
        meta = json.loads(str(f["metadata"]))
        bounds = np.cumsum(np.concatenate([[0], f["steps"]]))
        demos = [dict(seed=int(s), actions=f["action"][a:b], success=bool(ok), state_sha256=str(h))
                 for s, a, b, ok, h in zip(f["seed"], bounds[:-1], bounds[1:], f["success"], f["state_sha256"])]
    return demos, meta


_worker_env = None
_worker_absolute = False


def _start_worker(task: str, seed: int, absolute: bool) -> None:
    import torch

    from . import RobomimicEnv

    global _worker_env, _worker_absolute
    torch.set_num_threads(1)
    _worker_env = RobomimicEnv(task, seed=seed, terminate_on_success=False, return_state=True)
    _worker_absolute = absolute


def _replay(demo: dict[str, Any]) -> tuple[dict, str, bool]:
    """One demo replayed in this worker's env: the writer's arrays, the MuJoCo XML and the final success.

    With the worker's ``absolute``, the arrays' ``actions`` are the absolute actions that set
    the controllers' goals the recorded delta actions set (:func:`~.absolute_actions.goal_actions`).
    """
    import torch
    from torchrl.envs.utils import step_mdp

    from .absolute_actions import goal_actions

    env = _worker_env
    env.set_seed(demo["seed"])
    td = env.reset()
    steps, goals = [], []
    for action in demo["actions"]:
        td["action"] = torch.from_numpy(action)
        td = env.step(td)
        steps.append(td)
        if _worker_absolute:
            goals.append(goal_actions(env.suite_env, action))
        td = step_mdp(td, keep_other=True)
    rollout = torch.stack(steps)
    keys = [key for key, _ in env.task_spec.obs_keys]
    arrays = episode_steps(rollout, keys)
    if _worker_absolute:
        arrays["actions"] = np.stack(goals)
    return arrays, env.suite_env.sim.model.get_xml(), env.success()


def replay_action_record(path: str | Path, out: str | Path, workers: int = 1, first: int | None = None,
                         progress: bool = True, absolute: bool = False) -> int:
    """Rebuilds the HDF5 demos of action record ``path`` (its ``first`` ones) into ``out``; returns the number of demos.

    With ``absolute`` the file is that of the record's task with absolute actions
    (:func:`~rapac_rl.data.robomimic_low_dim.absolute_task`): the same states, and as actions
    the poses the recorded delta actions made the controllers reach for. A partly written
    ``out`` (an interrupted replay) is continued. Raises ``RuntimeError`` naming the demo whose
    replayed states or outcome differ from the record's.
    """
    from rapac_rl.progress import progress_bar

    from .suite import make_suite_env

    demos, meta = load_action_record(path)
    if first is not None and first < len(demos):
        demos = demos[:first]
        meta["next_episode"] = demos[-1]["seed"] - meta["seed"] + 1
    task = absolute_task(meta["task"]) if absolute else meta["task"]
    _, env_args = make_suite_env(task, seed=meta["seed"])
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    with DemoWriter(out, env_args) as writer:
        done = len(writer)
        if done and ([int(writer.data[n].attrs["seed"]) for n in writer.demos] != [d["seed"] for d in demos[:done]]
                     or writer.data.attrs.get("task", task) != task):
            raise RuntimeError(f"{out} holds other demos than {path}; write the replay to another file")
        todo = demos[done:]
        bar = progress_bar(len(demos), f"{task} replay", initial=done, disable=not progress)
        with ProcessPoolExecutor(max(1, workers), mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_start_worker, initargs=(meta["task"], meta["seed"], absolute)) as pool:
            for demo, (steps, xml, success) in zip(todo, pool.map(_replay, todo)):
                if state_digest(steps["states"]) != demo["state_sha256"] or success != demo["success"]:
                    raise RuntimeError(
                        f"{path}: the demo of seed {demo['seed']} (demo_{len(writer)}) replays to other states "
                        f"than recorded (recorded with {meta['versions']}); rebuild it with the scripted "
                        "expert instead (python -m rapac_rl.envs.robomimic.record without --from-record)")
                writer.add(steps, model_file=xml, seed=demo["seed"], success=success)
                bar.update(1)
        bar.close()
        write_run_attrs(writer, task, meta["seed"], meta["next_episode"])
        return len(writer)


def write_run_attrs(writer: DemoWriter, task: str, seed: int, next_episode: int) -> None:
    """The recording run's attributes on ``data``: task, construction seed, next episode, versions."""
    import mujoco
    import robosuite

    writer.set_attrs(task=task, seed=seed, next_episode=next_episode,
                     versions=json.dumps({"robosuite": robosuite.__version__, "mujoco": mujoco.__version__}))
