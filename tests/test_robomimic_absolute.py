"""RoboMimic's absolute-action tasks: the 6-d rotation maps, goals read off a delta step drive the
absolute env along the same states, and a delta record replays into an absolute task's file."""

from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

pytest.importorskip("robosuite")

from torchrl.envs.utils import check_env_specs, step_mdp  # noqa: E402

from rapac_rl.data.task_demos import load_task_demos  # noqa: E402
from rapac_rl.envs import make_env  # noqa: E402
from rapac_rl.envs.robomimic.absolute_actions import from_6d, goal_actions, suite_action, to_6d  # noqa: E402
from rapac_rl.envs.robomimic.action_record import replay_action_record, save_action_record  # noqa: E402
from rapac_rl.policies.normalizer import rotation_6d  # noqa: E402

RECORDS = Path(__file__).parents[1] / "demo_records" / "robomimic"
torch.set_num_threads(1)


def test_6d_maps_invert_each_other_and_match_the_normalizer_layout():
    rotations = Rotation.random(64, random_state=0)
    matrices = rotations.as_matrix()
    six = to_6d(matrices)
    np.testing.assert_allclose(from_6d(six), matrices, atol=1e-12)
    np.testing.assert_allclose(six, rotation_6d(torch.from_numpy(rotations.as_quat())).numpy(), atol=1e-12)
    # a perturbed pair of columns maps to the nearest rotation, whose axis-angle robosuite reads
    noisy = six + 0.01 * np.random.default_rng(0).standard_normal(six.shape)
    actions = np.concatenate([np.zeros((64, 3)), noisy, np.ones((64, 1))], axis=1)
    rotvecs = np.stack([suite_action(a)[3:6] for a in actions])
    angle = (Rotation.from_rotvec(rotvecs) * rotations.inv()).magnitude()
    assert angle.max() < 0.05 and np.linalg.det(from_6d(noisy)).min() > 0.999


@pytest.mark.parametrize("task,arms", [("square", 1), ("transport", 2)])
def test_goals_of_delta_steps_drive_the_absolute_env_along_the_same_states(task, arms):
    delta = make_env(f"robomimic/{task}", seed=0, return_state=True)
    absolute = make_env(f"robomimic/{task}_abs", seed=0, return_state=True)
    check_env_specs(absolute)
    assert absolute.action_spec.shape == (10 * arms,)
    delta.set_seed(4)
    absolute.set_seed(4)
    td_delta, td_abs = delta.reset(), absolute.reset()
    generator = torch.Generator().manual_seed(0)
    gaps = []
    for _ in range(15):
        action = torch.rand(7 * arms, generator=generator) * 2 - 1
        td_delta = delta.step(td_delta.set("action", action))
        goal = goal_actions(delta.suite_env, action.numpy())
        td_abs = absolute.step(td_abs.set("action", torch.from_numpy(goal).float()))
        gaps.append((td_delta["next", "sim_state"] - td_abs["next", "sim_state"]).abs().max().item())
        td_delta, td_abs = step_mdp(td_delta), step_mdp(td_abs)
    # float32 goals: the two differ by rounding, which the next goal does not accumulate
    assert max(gaps) < 1e-4
    moved = (td_abs["sim_state"] - absolute.reset()["sim_state"]).abs().max().item()
    assert moved > 1e-2


def test_a_delta_record_replays_into_the_absolute_task(tmp_path):
    record = RECORDS / "square.npz"
    out = tmp_path / "square_abs.hdf5"
    assert replay_action_record(record, out, first=1, progress=False, absolute=True) == 1
    steps, task = load_task_demos(out)
    assert task == "robomimic/square_abs" and steps["action"].shape[-1] == 10
    # the absolute actions, run from the demo's start, reach its states (within the float32
    # rounding of the goals, which contacts amplify) and its success
    env = make_env("robomimic/square_abs", seed=0, return_state=True, terminate_on_success=False)
    with h5py.File(out, "r") as f:
        demo = f["data/demo_0"]
        states, actions, seed = demo["states"][:], demo["actions"][:], int(demo.attrs["seed"])
    env.set_seed(seed)
    td = env.reset()
    assert np.array_equal(td["sim_state"].numpy(), states[0])
    gaps = []
    for t, action in enumerate(actions[:-1]):
        td = env.step(td.set("action", torch.from_numpy(action).float()))
        gaps.append(np.abs(td["next", "sim_state"].numpy() - states[t + 1]).max())
        td = step_mdp(td)
    env.step(td.set("action", torch.from_numpy(actions[-1]).float()))
    assert max(gaps) < 0.05 and env.success()
    with pytest.raises(ValueError, match="absolute actions, replayed from a delta task's record"):
        save_action_record(out, tmp_path / "square_abs.npz")


def test_the_demos_command_names_what_an_absolute_task_replays(tmp_path):
    from rapac_rl.cli.demos import main

    with pytest.raises(SystemExit, match="record robomimic/square with --save-record"):
        main(["robomimic/square_abs", "--out", str(tmp_path / "a.hdf5")])
    with pytest.raises(SystemExit, match="records 'can', not 'square'"):
        main(["robomimic/square_abs", "--out", str(tmp_path / "a.hdf5"), "--from-record", str(RECORDS / "can.npz")])
