"""A Kinetix reset restarts a copy in place, with the trajectories of a freshly built space, bit for bit."""

import numpy as np
import pytest

from rapac_rl.envs.kinetix import LEVELS
from rapac_rl.envs.kinetix.batch import SceneBatch


def random_action(rng: np.random.Generator, n: int) -> np.ndarray:
    action = rng.uniform(-1.0, 1.0, (n, 6))
    action[:, 4:] = np.abs(action[:, 4:])  # thrusters push only
    return action


def run_episodes(level: str, copies: int, steps: int, seed: int) -> list[tuple[int, list, list, list]]:
    """Random actions on one batch, copies reset at the end of an episode or at random; its episodes.

    Each episode is (copy, actions, states after each step, rewards), states starting with the reset's.
    """
    rng = np.random.default_rng(seed)
    sim = SceneBatch(level, copies)
    sim.step(random_action(rng, copies))
    sim.reset()  # a reset of copies that have run restarts them too
    open_episodes = [(row, [], [sim.get_state([row])[0].copy()], []) for row in range(copies)]
    episodes = []
    for _ in range(steps):
        action = random_action(rng, copies)
        reward = sim.step(action)
        state = sim.get_state()
        for row, (_, actions, states, rewards) in enumerate(open_episodes):
            actions.append(action[row].copy())
            states.append(state[row].copy())
            rewards.append(reward[row])
        ended = np.flatnonzero((reward != 0) | (rng.random(copies) < 0.04)).tolist()
        if ended:
            sim.reset(ended)
            for row in ended:
                episodes.append(open_episodes[row])
                open_episodes[row] = (row, [], [sim.get_state([row])[0].copy()], [])
    return episodes + [e for e in open_episodes if e[1]]


@pytest.mark.parametrize("level", LEVELS)
def test_restarted_copies_follow_a_fresh_space_bit_for_bit(level):
    copies = 3
    episodes = run_episodes(level, copies, steps=200, seed=LEVELS.index(level))
    assert len(episodes) > copies  # copies were restarted mid-run
    for row, actions, states, rewards in episodes:
        fresh = SceneBatch(level, copies)  # built for this episode, as resets did before
        action = np.zeros((copies, 6))
        assert fresh.get_state([row])[0].tobytes() == states[0].tobytes()
        for t, (a, state, reward) in enumerate(zip(actions, states[1:], rewards)):
            action[row] = a
            assert fresh.step(action)[row] == reward
            assert fresh.get_state([row])[0].tobytes() == state.tobytes(), f"{level}: copy {row} drifts at step {t}"


def test_restart_keeps_the_copy_objects_and_clears_the_contact_flags():
    sim = SceneBatch("cartpole_thrust", 2)
    bodies, shapes = sim.copies[0].bodies, sim.copies[0].shapes
    sim.contacts[:] = True
    sim.reset([0])
    assert sim.copies[0].bodies is bodies and sim.copies[0].shapes is shapes
    assert sim.contacts.tolist() == [[False, False], [True, True]]
