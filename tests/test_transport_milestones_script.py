"""scripts/transport_milestones.py: the milestones read from the simulator, and the expert reaching them in order."""

import pytest

from project_scripts import load_script
from rapac_rl.envs.robomimic import RobomimicEnv


def test_a_lid_raised_in_the_simulator_is_lifted_from_that_step_and_nothing_else_is():
    script = load_script("transport_milestones")
    env = RobomimicEnv("transport", seed=0, terminate_on_success=False)
    env.reset()
    tracker = script.MilestoneTracker(env)
    tracker.update(0)
    assert tracker.first == {}
    sim = env.suite_env.sim
    lid = sim.model.body_name2id("transport_start_bin_lid_root")
    address = sim.model.jnt_qposadr[sim.model.body_jntadr[lid]]
    sim.data.qpos[address + 2] += 0.10
    sim.forward()
    tracker.update(7)
    tracker.update(8)
    assert tracker.first == {"lid_lifted": 7}
    rows = [line.split() for line in script.summary([tracker.first]).splitlines()]
    assert rows[0] == ["lid_lifted", "1", "of", "1", "median", "step", "7"]
    assert rows[1] == ["hammer_lifted", "0", "of", "1", "-"]


@pytest.mark.slow
def test_the_expert_reaches_every_milestone_in_the_task_order():
    script = load_script("transport_milestones")
    [first] = script.expert_episodes(1, seed=0)
    assert set(first) == set(script.MILESTONES)
    assert first["lid_lifted"] < first["hammer_lifted"] < first["hammer_presented"] < first["hammer_in_target_bin"]
    assert first["trash_lifted"] < first["trash_in_trash_bin"] <= first["success"]
    assert first["success"] == max(first.values())
