"""Training demonstrations from either on-disk format, with the task they were recorded on.

- a folder of :mod:`rapac_rl.data.demos` (``python -m rapac_rl.demos``; Kinetix);
- an HDF5 file in robomimic's layout (:mod:`rapac_rl.data.robomimic_hdf5`:
  ``python -m rapac_rl.envs.robomimic.record`` or robomimic's own low-dim datasets).

Both give flat steps ``[T]`` with ``observation``, ``action`` and ``episode`` (episodes
contiguous), what :func:`rapac_rl.data.samples.sample_buffer` reads.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict

from rapac_rl.data.robomimic_low_dim import task_of_env_args

HDF5_SUFFIXES = (".hdf5", ".h5")


def robomimic_task(env_args: dict) -> str | None:
    """``"robomimic/<task>"`` for robomimic env metadata (``{"env_name": "PickPlaceCan"}`` -> ``"robomimic/can"``), or None."""
    task = task_of_env_args(env_args)
    return None if task is None else f"robomimic/{task}"


def load_task_demos(path: str | Path, filter_key: str | None = None) -> tuple[TensorDict, str | None]:
    """The demonstration steps at ``path`` and the task they hold (None where the file does not say).

    Args:
        path: a demonstrations folder or a robomimic-layout HDF5 file, or several joined by
            commas (e.g. demonstrations and DAgger episodes): their steps in that order, episode
            ids renumbered to stay distinct, with the entries all of them hold.
        filter_key: HDF5 only: read the demos of ``mask/<filter_key>`` (e.g. ``"train"``).

    Examples:
        >>> import tempfile, numpy as np
        >>> from rapac_rl.data.robomimic_hdf5 import DemoWriter
        >>> path = tempfile.mkdtemp() + "/can.hdf5"
        >>> obs = {"object": np.zeros((3, 14)), "robot0_eef_pos": np.zeros((3, 3)),
        ...        "robot0_eef_quat": np.zeros((3, 4)), "robot0_gripper_qpos": np.zeros((3, 2))}
        >>> with DemoWriter(path, env_args={"env_name": "PickPlaceCan"}) as w:
        ...     _ = w.add(dict(obs=obs, next_obs=obs, actions=np.zeros((3, 7)),
        ...                    rewards=np.zeros(3), states=np.zeros((3, 71))), model_file="")
        >>> steps, task = load_task_demos(path)
        >>> steps["observation"].shape, task
        (torch.Size([3, 23]), 'robomimic/can')
    """
    if "," in str(path):
        return _joined([load_task_demos(part, filter_key) for part in str(path).split(",")], str(path))
    path = Path(path)
    if path.suffix in HDF5_SUFFIXES:
        from rapac_rl.data.robomimic_hdf5 import env_args, load_robomimic_hdf5

        return load_robomimic_hdf5(path, filter_key=filter_key), robomimic_task(env_args(path))
    if filter_key is not None:
        raise ValueError(f"filter_key applies to robomimic HDF5 files, not to the folder {path}")
    from rapac_rl.data.demos import load_demos

    demos, metadata = load_demos(path)
    return demos, metadata.get("env")


def _joined(parts: list[tuple[TensorDict, str | None]], path: str) -> tuple[TensorDict, str | None]:
    tasks = {task for _, task in parts}
    if len(tasks) > 1:
        raise ValueError(f"{path} joins demonstrations of several tasks: {sorted(map(str, tasks))}")
    keys = set.intersection(*(set(demos.keys()) for demos, _ in parts))
    steps, offset = [], 0
    for demos, _ in parts:
        demos = demos.select(*keys).clone(recurse=False)
        episode = demos.get("episode")
        demos.set("episode", episode - episode.min() + offset)
        offset = int(demos.get("episode").max()) + 1
        steps.append(demos)
    return torch.cat(steps), tasks.pop()


def with_actions(demos: TensorDict, key: str) -> TensorDict:
    """``demos`` with its ``action`` entry taken from ``key`` (the steps are shared, not copied).

    Kinetix demonstrations hold both the executed ``action`` (after the recording's action
    noise and clipping) and the expert's ``planned_action``; a policy can clone either.

    Examples:
        >>> import torch
        >>> demos = TensorDict(action=torch.zeros(3, 2), planned_action=torch.ones(3, 2), batch_size=[3])
        >>> with_actions(demos, "planned_action")["action"].sum().item()
        6.0
    """
    if key == "action":
        return demos
    if key not in demos.keys():
        raise ValueError(f"these demonstrations have no {key!r} entry to train on "
                         f"(entries: {', '.join(sorted(demos.keys()))})")
    out = demos.clone(recurse=False)
    out.set("action", demos.get(key))
    return out


def first_episodes(demos: TensorDict, count: int) -> TensorDict:
    """The steps of the first ``count`` episodes of ``demos`` (in recording order), e.g. for a data-size ablation.

    Examples:
        >>> import torch
        >>> demos = TensorDict(episode=torch.tensor([0, 0, 1, 2, 2]), batch_size=[5])
        >>> first_episodes(demos, 2)["episode"].tolist()
        [0, 0, 1]
    """
    episodes = demos["episode"]
    ids = torch.unique_consecutive(episodes)
    if not 1 <= count <= len(ids):
        raise ValueError(f"asked for the first {count} episodes, but these demonstrations hold {len(ids)}")
    return demos[torch.isin(episodes, ids[:count])]


def successful_episodes(demos: TensorDict) -> TensorDict:
    """The steps of the episodes of ``demos`` that end in success (RTC trains on those only).

    Examples:
        >>> import torch
        >>> demos = TensorDict(episode=torch.tensor([0, 0, 1, 2, 2]),
        ...                    success=torch.tensor([[False], [True], [False], [False], [True]]), batch_size=[5])
        >>> successful_episodes(demos)["episode"].tolist()
        [0, 0, 2, 2]
    """
    if "success" not in demos.keys():
        raise ValueError("these demonstrations have no 'success' entry to keep the successful episodes by")
    episodes, success = demos["episode"], demos["success"].reshape(-1)
    ids, counts = torch.unique_consecutive(episodes, return_counts=True)
    kept = ids[success[counts.cumsum(0) - 1]]
    if not len(kept):
        raise ValueError(f"none of these demonstrations' {len(ids)} episodes ends in success")
    return demos[torch.isin(episodes, kept)]
