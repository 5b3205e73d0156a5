"""The runnable examples in the public docstrings still run."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "rapac_rl.transforms.delay_models",
    "rapac_rl.transforms.delay_estimators",
    "rapac_rl.transforms.delayed_action_chunk",
    "rapac_rl.transforms.action_noise",
    "rapac_rl.policies.chunk_actor",
    "rapac_rl.policies.scripted",
    "rapac_rl.envs.gym_tasks",
    "rapac_rl.rollouts",
    "rapac_rl.policies.flow_mixer",
    "rapac_rl.policies.flow_policy",
    "rapac_rl.policies.normalizer",
    "rapac_rl.policies.pending_encoder",
    "rapac_rl.policies.lora",
    "rapac_rl.policies.rapac",
    "rapac_rl.policies.checkpoint",
    "rapac_rl.baselines.rtc",
    "rapac_rl.baselines.a2c2",
    "rapac_rl.data.samples",
    "rapac_rl.data.demos",
    "rapac_rl.experts.config",
    "rapac_rl.experts.cost",
    "rapac_rl.experts.mppi",
    "rapac_rl.experts.episodes",
    "rapac_rl.experts.teacher",
    "rapac_rl.experts.dagger",
    "rapac_rl.envs.robomimic.tasks",
    "rapac_rl.envs.robomimic.suite",
    "rapac_rl.envs.robomimic.env",
    "rapac_rl.experts.robomimic.control",
    "rapac_rl.experts.robomimic.machine",
    "rapac_rl.experts.robomimic.can",
    "rapac_rl.experts.robomimic.square",
    "rapac_rl.experts.robomimic.transport",
    "rapac_rl.experts.robomimic.episodes",
    "rapac_rl.data.robomimic_hdf5",
    "rapac_rl.data.robomimic_low_dim",
    "rapac_rl.data.demo_records",
    "rapac_rl.envs.kinetix",
    "rapac_rl.envs.kinetix.gym_env",
    "rapac_rl.extras",
    "rapac_rl.data.task_demos",
    "rapac_rl.policies.generator_actor",
    "rapac_rl.policies.dit",
    "rapac_rl.policies.diffusion_policy",
    "rapac_rl.policies.pending_tokens",
    "rapac_rl.policies.ema",
    "rapac_rl.transforms.observation_history",
    "rapac_rl.transforms.episode_budget",
    "rapac_rl.atomic_files",
    "rapac_rl.remote.service",
    "rapac_rl.remote.protocol",
    "rapac_rl.remote.server",
    "rapac_rl.remote.actor",
    "rapac_rl.remote.control_loop",
    "rapac_rl.remote.trace",
    "rapac_rl.remote.proxy",
    "rapac_rl.results",
    "rapac_rl.progress",
    "rapac_rl.arguments",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0
