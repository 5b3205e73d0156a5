"""The Kinetix levels as gymnasium envs: registered on ``import rapac_rl.envs``, checked by
gymnasium's own checker, and stepping exactly like the torchrl env they are a view of."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from rapac_rl.envs.kinetix import GYM_ID, LEVELS, make_kinetix_env


def test_importing_the_envs_package_registers_every_level():
    import rapac_rl.envs  # noqa: F401  (this module's imports have run it already)

    assert sorted(i for i in gym.registry if i.startswith("rapac_rl/")) == sorted(GYM_ID.format(level=l) for l in LEVELS)
    obs, _ = gym.make("rapac_rl/Kinetix-cartpole_thrust-v0").reset(seed=0)
    assert obs.shape == (108,)


def test_the_module_prefix_imports_the_registration():
    code = ("import gymnasium as gym\n"
            "print('rapac_rl/Kinetix-h17_unicycle-v0' in gym.registry)\n"
            "env = gym.make('rapac_rl.envs:rapac_rl/Kinetix-h17_unicycle-v0')\n"
            "print(env.spec.id, env.spec.kwargs['level'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=os.environ | {"PYTHONPATH": str(Path(__file__).resolve().parents[1])}).stdout
    assert out.split() == ["False", "rapac_rl/Kinetix-h17_unicycle-v0", "h17_unicycle"]


@pytest.mark.parametrize("level", LEVELS)
def test_gymnasium_env_checker_passes(level):
    env = gym.make(GYM_ID.format(level=level), render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker reports through warnings
        check_env(env.unwrapped)
    assert env.unwrapped.render().shape == (200, 200, 3)


@pytest.mark.parametrize("level", ["hard_lunar_lander", "mjc_walker"])
def test_same_trajectory_as_the_torchrl_env(level):
    steps, seed = 24, 7
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 6)).astype(np.float32)
    options = dict(dense_reward=True, max_steps=steps)

    torchrl_env = make_kinetix_env(level, seed=seed, **options)
    td = torchrl_env.reset()
    first_torchrl, nxt = td["observation"][0].numpy(), []
    for action in actions:
        td = torchrl_env.step(td.set("action", torch.from_numpy(action)[None]))
        nxt.append(td["next"][0])
        td = td["next"].select("observation")
    nxt = torch.stack(nxt)

    gym_env = gym.make(GYM_ID.format(level=level), **options)
    first_gym, _ = gym_env.reset(seed=seed)
    rows = [gym_env.step(a) for a in actions]
    np.testing.assert_array_equal(first_gym, first_torchrl)
    np.testing.assert_array_equal(np.stack([obs for obs, *_ in rows]), nxt["observation"].numpy())
    np.testing.assert_array_equal(np.stack([info["applied_action"] for *_, info in rows]),
                                  nxt["applied_action"].numpy())
    np.testing.assert_array_equal(np.float32([reward for _, reward, *_ in rows]), nxt["reward"][:, 0].numpy())
    assert [row[2] for row in rows] == nxt["terminated"][:, 0].tolist()
    assert [row[3] for row in rows] == nxt["truncated"][:, 0].tolist()
    assert [info["success"] for *_, info in rows] == nxt["success"][:, 0].tolist()
    assert rows[-1][3] and not any(row[3] for row in rows[:-1])  # truncated at max_steps, not before
    assert np.abs(nxt["applied_action"].numpy() - actions.clip(-1, 1)).max() > 0.05  # the noise is there
