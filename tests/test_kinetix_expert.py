"""The MPPI expert: it solves an easy level, plans without touching the real env, and
its stale / committed execution modes do what they say."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rapac_rl.envs.kinetix import make_kinetix_env
from rapac_rl.experts import MPPIExpert, expert_config, run_episode
from rapac_rl.experts.episodes import episode_seed
from rapac_rl.cli.kinetix_expert_eval import demo_successes, markdown_table

torch.set_num_threads(1)


def small_expert(level: str, seed: int = 0, **budget):
    env = make_kinetix_env(level, num_envs=1, seed=seed)
    budget = {"samples": 24, "horizon": 24, **budget}
    return env, MPPIExpert(env, expert_config(level, **budget), seed=seed)


def test_expert_solves_cartpole_thrust_with_noise():
    env, expert = small_expert("cartpole_thrust")
    outcomes = [run_episode(env, expert, episode_seed(0, e)) for e in range(4)]
    # measured: 4/4 with this budget (64 samples: 1.00 over 200 episodes, docs/kinetix_experts.md)
    assert sum(o.success for o in outcomes) >= 3
    assert all(o.steps < 256 for o in outcomes if o.success)


def test_planning_leaves_the_real_env_alone():
    env = make_kinetix_env("cartpole_thrust", num_envs=2, seed=0)
    td = env.reset()
    for _ in range(5):
        td = env.step(td.set("action", torch.rand(2, 6)))["next"].select("observation")
    state, steps = env.get_physics_state(), env.step_counts
    expert = MPPIExpert(env, expert_config("cartpole_thrust", samples=8, horizon=8), seed=0)
    expert.plan(1, shift=0)
    expert.act(0)
    np.testing.assert_array_equal(env.get_physics_state(), state)
    np.testing.assert_array_equal(env.step_counts, steps)


def test_episodes_are_reproducible_from_their_seed():
    env, expert = small_expert("cartpole_thrust", samples=8, horizon=8)
    first = run_episode(env, expert, seed=3, max_steps=20, record=True)
    run_episode(env, expert, seed=4, max_steps=20)  # another episode in between
    again = run_episode(env, expert, seed=3, max_steps=20, record=True)
    np.testing.assert_array_equal(first.records["action"], again.records["action"])


def test_a_from_state_plan_depends_on_the_state_alone():
    env, expert = small_expert("hard_lunar_lander", samples=8, horizon=8, from_state=True)
    env.reset()
    first = expert.plan(0, shift=0)
    expert.rng = np.random.default_rng(123)  # another sampling stream and the first plan as warm start
    np.testing.assert_array_equal(expert.plan(0, shift=1), first)
    _, fresh = small_expert("hard_lunar_lander", seed=7, samples=8, horizon=8, from_state=True)
    np.testing.assert_array_equal(fresh.plan(0, state=env.get_physics_state([0])[0]), first)
    env.step(env.reset().set("action", torch.full((1, 6), 0.5)))
    assert not np.array_equal(expert.plan(0, shift=1), first)  # another state, another plan
    # off, it is left out of the recorded config, so older records' configs still compare equal
    assert "from_state" not in expert_config("hard_lunar_lander").to_dict()["planner"]
    assert expert.config.to_dict()["planner"]["from_state"] is True


def test_a_warm_start_handed_to_another_planner_gives_the_same_plan():
    env, expert = small_expert("hard_lunar_lander", samples=8, horizon=8)
    env.reset()
    expert.act(0)
    warm, rng_state = expert.warm_start(0), expert.rng.bit_generator.state
    own = expert.plan(0, shift=0)
    probe = MPPIExpert(env, expert.config)
    probe.rng.bit_generator.state = rng_state
    probe.set_warm_start(0, warm)
    np.testing.assert_array_equal(probe.plan(0, shift=0), own)
    probe.reset()  # a cold start plans something else from the same state and samples
    probe.rng.bit_generator.state = rng_state
    assert not np.array_equal(probe.plan(0, shift=0), own)
    with pytest.raises(ValueError, match="a warm start of shape"):
        probe.set_warm_start(0, warm[:3])


def test_committed_actions_lead_the_chunk():
    env, expert = small_expert("hard_lunar_lander", samples=8, horizon=8)
    env.reset()
    committed = np.zeros((3, 6))
    committed[:, 4:] = [[0.2, 0.9], [0.3, 0.8], [0.4, 0.7]]
    chunk = expert.plan(0, shift=0, committed=committed)
    np.testing.assert_allclose(chunk[:3], committed)


def test_stale_execution_replans_every_interval():
    env, expert = small_expert("cartpole_thrust", samples=8, horizon=16)
    calls = []
    plan = expert.plan
    expert.plan = lambda *a, **k: calls.append(k.get("shift")) or plan(*a, **k)
    run_episode(env, expert, seed=0, delay=4, interval=4, max_steps=17)
    assert calls == [0, 4, 4, 4, 4]  # t = 0, 4, 8, 12, 16
    with pytest.raises(ValueError):
        run_episode(env, expert, seed=0, delay=5, interval=4)


def numbered_planner(expert, horizon: int = 16):
    """Replaces ``expert.plan`` by chunks k = 0, 1, ... with entry 4 = 0.1 (k + 1) + 0.01 * index; returns the calls."""
    calls = []

    def plan(*args, **kwargs):
        chunk = np.zeros((horizon, 6))
        chunk[:, 4] = 0.1 * (len(calls) + 1) + 0.01 * np.arange(horizon)
        calls.append(kwargs)
        return chunk

    expert.plan = plan
    return calls


def test_open_loop_mode_runs_each_plan_from_its_start():
    from rapac_rl.cli.kinetix_expert_eval import MODES

    env, expert = small_expert("cartpole_thrust", samples=8, horizon=16)
    calls = numbered_planner(expert)
    delay, interval, committed = MODES["open4"]
    episode = run_episode(env, expert, seed=0, delay=delay, interval=interval,
                          committed=committed, record=True, max_steps=12)
    assert [c["shift"] for c in calls] == [0, 4, 4]
    expected = [0.1 * (t // 4 + 1) + 0.01 * (t % 4) for t in range(12)]
    np.testing.assert_allclose(episode.records["planned_action"][:, 4], expected, rtol=1e-6)


@pytest.mark.parametrize("delay", [2, 4])
def test_stale_mode_installs_every_chunk_at_its_arrival(delay):
    # the chunk requested at t = 4k runs its entries delay.. from t = 4k + delay on (request
    # alignment); the loop before the executor never installed one when delay == interval
    env, expert = small_expert("cartpole_thrust", samples=8, horizon=16)
    calls = numbered_planner(expert)
    episode = run_episode(env, expert, seed=0, delay=delay, interval=4, record=True, max_steps=20)
    chunk = [0 if t < 4 + delay else (t - delay) // 4 for t in range(20)]  # the plan each step runs
    expected = [0.1 * (k + 1) + 0.01 * (t if k == 0 else delay + (t - delay) % 4) for t, k in enumerate(chunk)]
    np.testing.assert_allclose(episode.records["planned_action"][:, 4], expected, rtol=1e-6)
    assert len(calls) == 5 and all(c["committed"] is None for c in calls)


def test_a_delay_aware_planner_is_told_the_actions_that_run_while_its_chunk_is_in_flight():
    env, expert = small_expert("cartpole_thrust", samples=8, horizon=16)
    calls = numbered_planner(expert)
    episode = run_episode(env, expert, seed=0, delay=3, interval=4, committed=True, record=True, max_steps=16)
    planned = episode.records["planned_action"]
    assert calls[0]["committed"] is None  # the first request is served at once
    for k, call in enumerate(calls[1:], start=1):
        np.testing.assert_array_equal(call["committed"], planned[4 * k:4 * k + 3])


def test_markdown_table_reports_rate_error_and_count():
    results = {"catapult": {"modes": {"free": {"success": [True, True, False, True]}}}}
    table = markdown_table(results)
    assert "0.750 ± 0.217 (4)" in table


def test_table_adds_the_demonstrations_of_the_same_expert(tmp_path):
    from rapac_rl.data.demos import new_metadata, write_metadata

    config = {"planner": {"samples": 64}, "cost": {}}
    results = {"catapult": {"config": config, "modes": {"stale4": {"success": [False, True]}}},
               "trampoline": {"config": config, "modes": {"stale4": {"success": [False]}}}}
    meta = new_metadata("catapult", seed=0, episodes=3, expert={"name": "mppi", "config": config})
    meta["episode_success"] = {"0": True, "1": True, "2": False}
    write_metadata(tmp_path / "catapult", meta)
    table = markdown_table(results, demos=demo_successes(results, tmp_path))
    assert "| catapult | 0.500 ± 0.354 (2) | 0.667 ± 0.272 (3) |" in table
    assert "| trampoline | 0.000 ± 0.000 (1) | - |" in table
    meta["expert"]["config"] = {"planner": {"samples": 32}, "cost": {}}
    write_metadata(tmp_path / "catapult", meta)
    with pytest.raises(SystemExit, match="catapult"):
        demo_successes(results, tmp_path)


def test_via_routes_the_distance_over_an_obstacle():
    from rapac_rl.envs.kinetix import SceneBatch
    from rapac_rl.experts.config import CostConfig, ExpertConfig
    from rapac_rl.experts.cost import RolloutCost

    plan = SceneBatch("chain_lander", num_envs=1).plan
    cost = RolloutCost(plan, CostConfig(via=(3.0, 2.0)), horizon=4)
    blue = 4.0 + 0.5j
    green = np.array([1.0 + 1.0j, 3.5 + 1.0j])  # before the via point's x, past it
    route = cost.route(green, blue)
    np.testing.assert_allclose(route[0], abs(green[0] - (3 + 2j)) + abs((3 + 2j) - blue))
    np.testing.assert_allclose(route[1], abs(green[1] - blue))
    # off by default, and then absent from the recorded config (older records stay equal)
    assert "via" not in ExpertConfig().to_dict()["cost"]
    assert ExpertConfig(cost=CostConfig(via=(3.0, 2.0))).to_dict()["cost"]["via"] == [3.0, 2.0]


def test_stale_episodes_of_the_loop_before_the_executor_are_not_continued(tmp_path):
    import json

    from rapac_rl.cli.kinetix_expert_eval import evaluate, parse_args

    old = {"success": [False, True], "steps": [40, 44], "seconds": [1.0, 1.0]}  # no "timeline": the old loop
    config = expert_config("cartpole_thrust").to_dict()
    (tmp_path / "results.json").write_text(json.dumps(
        {"cartpole_thrust": {"config": config, "modes": {"stale4": dict(old), "free": dict(old)}}}))

    def run(mode: str, episodes: int) -> dict:
        return evaluate(parse_args(["--levels", "cartpole_thrust", "--modes", mode, "--episodes", str(episodes),
                                    "--out", str(tmp_path)]))

    with pytest.raises(SystemExit, match="cartpole_thrust's stale4 episodes of timeline 1"):
        run("stale4", 3)
    assert run("stale4", 2)["cartpole_thrust"]["modes"]["stale4"] == old  # nothing to add: kept as it is
