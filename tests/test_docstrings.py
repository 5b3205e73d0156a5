"""The runnable examples in the public docstrings still run."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "rapac_rl.transforms.delay_models",
    "rapac_rl.transforms.delayed_action_chunk",
    "rapac_rl.transforms.action_noise",
    "rapac_rl.policies.chunk_actor",
    "rapac_rl.policies.scripted",
    "rapac_rl.envs.gym_tasks",
    "rapac_rl.rollouts",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0
