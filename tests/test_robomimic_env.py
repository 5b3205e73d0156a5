"""RoboMimic tasks on robosuite: specs, observations, seeding, sim state, frames, experts."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from rapac_rl.envs import list_envs, make_env
from rapac_rl.envs.robomimic import RobomimicEnv

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def can() -> RobomimicEnv:
    return make_env("robomimic/can", seed=0, return_state=True)


def test_listed():
    assert {"robomimic/can", "robomimic/square", "robomimic/transport"} <= set(list_envs())


def test_can_specs_and_layout(can):
    check_env_specs(can)
    td = can.reset()
    assert td["observation"].shape == (23,)
    parts = [td[k] for k in ("object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")]
    assert torch.equal(td["observation"], torch.cat(parts))
    assert td["object"][:3].abs().sum() > 0  # the relative pose is filled at reset
    assert not td["success"].item() and not can.success()
    assert can.action_spec.shape == (7,)


def test_seed_reproducible_and_state_round_trip(can):
    torch.manual_seed(0)
    can.set_seed(7)
    first = can.rollout(5)
    can.set_seed(7)
    second = can.rollout(5)
    assert torch.equal(first[0]["observation"], second[0]["observation"])
    assert not torch.equal(first[0]["object"], can.reset()["object"])
    # with the arm at rest the step's observation (sampled at a sub-step) matches its state
    hold = lambda td: td.set("action", torch.zeros(7))
    first = can.rollout(5, policy=hold)
    state = first[-1]["next", "sim_state"]
    restored = can.reset(first[-1]["next"].select("sim_state"))
    assert torch.allclose(restored["sim_state"][1:], state[1:])
    assert torch.allclose(restored["robot0_eef_pos"], first[-1]["next", "robot0_eef_pos"],
                          atol=2e-3)


def test_success_from_the_task_check(can):
    can.reset()
    in_bin = np.r_[0.2, 0.4, 0.86, 1.0, 0.0, 0.0, 0.0]  # inside bin 2, gripper far away
    can.suite_env.sim.data.set_joint_qpos("Can_joint0", in_bin)
    solved = TensorDict(sim_state=torch.from_numpy(can.get_sim_state()))
    td = can.reset(solved)
    assert td["success"].item() and can.success()


@pytest.mark.parametrize("task,obs,act", [("square", 23, 7), ("transport", 59, 14)])
def test_other_tasks_build_and_step(task, obs, act):
    env = make_env(f"robomimic/{task}", seed=0)
    td = env.rollout(3)
    assert td["observation"].shape == (3, obs) and td["action"].shape == (3, act)
    assert not td["next", "success"].any()


@pytest.mark.parametrize("task", ["can", "square", "transport"])
def test_layout_quaternions_are_where_the_observation_has_them(task):
    from rapac_rl.data.robomimic_low_dim import LOW_DIM

    env = RobomimicEnv(task, seed=0)
    obs = env.reset()["observation"].double()
    suite_quats = [torch.as_tensor(v, dtype=torch.float64)
                   for k, v in env.suite_env._get_observations(force_update=True).items()
                   if k.endswith("_quat")]
    starts = LOW_DIM[task].quaternions
    assert len(starts) == len(suite_quats)
    for s in starts:
        assert any(torch.allclose(obs[s:s + 4], q, atol=1e-5) for q in suite_quats), f"no quaternion at {s}"


def test_transport_actions_are_world_frame():
    env = RobomimicEnv("transport", seed=0)
    env.reset()
    start = [env.suite_env.sim.data.site_xpos[r.eef_site_id["right"]].copy()
             for r in env.suite_env.robots]
    action = np.zeros(14)
    action[0] = action[7] = 0.5  # +x in the world for both arms
    for _ in range(5):
        env.suite_env.step(action)
    for robot, before in zip(env.suite_env.robots, start):
        moved = env.suite_env.sim.data.site_xpos[robot.eef_site_id["right"]] - before
        assert moved[0] > 0.015 and abs(moved[1]) < 0.3 * moved[0]


def test_batched_serial():
    env = make_env("robomimic/can", num_envs=2, seed=0, parallel=False)
    td = env.rand_step(env.reset())
    assert td["observation"].shape == (2, 23) and td["next", "done"].shape == (2, 1)
    assert not torch.equal(td["object"][0], td["object"][1])  # seeds 0 and 1


def test_can_expert_succeeds():
    from rapac_rl.experts.robomimic import make_expert, run_episode

    env = RobomimicEnv("can", seed=0, terminate_on_success=False)
    episode = run_episode(env, make_expert(env), seed=0)
    assert episode.success and episode.length < env.horizon
    assert episode.stages[-1] == "retreat"


@pytest.mark.slow
def test_square_expert_succeeds():
    from rapac_rl.experts.robomimic import make_expert, run_episode

    env = RobomimicEnv("square", seed=0, terminate_on_success=False)
    episode = run_episode(env, make_expert(env), seed=1)
    assert episode.success and "release" in episode.stages


@pytest.mark.slow
def test_record_resumes(tmp_path):
    from rapac_rl.data.robomimic_hdf5 import load_robomimic_hdf5
    from rapac_rl.cli.robomimic_demos import record

    path = tmp_path / "can.hdf5"
    assert record("can", 1, path, progress=False) == 1
    assert record("can", 2, path, progress=False) == 2
    with h5py.File(path, "r") as f:
        assert f["data"].attrs["next_episode"] == 2
        assert [f[f"data/demo_{i}"].attrs["seed"] for i in range(2)] == [0, 1]
        assert f["data/demo_0/states"].shape[1] == 71
    steps = load_robomimic_hdf5(path)
    assert steps["observation"].shape[-1] == 23 and steps["next", "reward"].max() == 1.0
