"""Test-session settings and shared fixtures.

One torch thread: the tests run tiny models, and on a small machine shared with other
work two intra-op threads made them up to a hundred times slower (each small op waits for
a second core).
"""

from pathlib import Path

import pytest
import torch

from rapac_rl.policies import FlowMixerConfig, FlowPolicy, save_checkpoint

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def untrained_cartpole_base(tmp_path_factory) -> Path:
    """An untrained ``cpu``-size flow base checkpoint of kinetix/cartpole_thrust (seeded)."""
    torch.manual_seed(0)
    policy = FlowPolicy(FlowMixerConfig(obs_dim=108, action_dim=6))
    path = tmp_path_factory.mktemp("untrained_base") / "base.pt"
    return save_checkpoint(path, kind="base", task="kinetix/cartpole_thrust", spec=policy.spec(),
                           state=policy.state_dict())
