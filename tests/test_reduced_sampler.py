"""The reduced sampler (DDIM in few steps) beside the paper's (DDPM in all 100), on one trained network."""

import pytest
import torch
from tensordict import TensorDict

from rapac_rl.cli.eval import build_parser
from rapac_rl.methods import load_actor
from rapac_rl.policies import CheckpointError, DiffusionActor
from robomimic_demos import ACTION_DIM, OBS_DIM
from test_checkpoint import save_base
from test_dit_policy import tiny_dit
from test_flow_policy import tiny_policy


def chunks(actor, obs, seed):
    actor.generator = torch.Generator().manual_seed(seed)
    return actor(obs.clone())["action_chunk"], actor.generator.get_state()


def test_ddim_and_ddpm_share_shapes_and_the_rng_contract(tmp_path):
    path = save_base(tmp_path / "base.pt", tiny_dit("ddim", steps=10), task="robomimic/can")
    obs = torch.randn(5, 2, OBS_DIM)
    td = TensorDict(observation_history=obs, batch_size=[5])
    ddim = load_actor(path)
    ddpm = load_actor(path, sampler=("ddpm", 100))
    assert (ddim.policy.schedule.sampler, ddim.policy.schedule.inference_steps) == ("ddim", 10)
    assert (ddpm.policy.schedule.sampler, ddpm.policy.schedule.inference_steps) == ("ddpm", 100)
    assert len(ddpm.policy.inference_scheduler.timesteps) == 100
    assert torch.equal(ddim.policy.net.head.weight, ddpm.policy.net.head.weight)
    (a, state_a), (b, state_b) = chunks(ddim, td, 0), chunks(ddpm, td, 0)
    assert a.shape == b.shape == (5, 16, ACTION_DIM)
    # both draw the same initial noise; DDIM then draws nothing more, DDPM a noise per step
    after_initial = torch.Generator().manual_seed(0)
    torch.randn(5, 16, ACTION_DIM, generator=after_initial)
    assert torch.equal(state_a, after_initial.get_state()) and not torch.equal(state_b, after_initial.get_state())
    # the same seed gives the same chunk, another seed another one, for both samplers
    for actor, first in ((ddim, a), (ddpm, b)):
        assert torch.equal(chunks(actor, td, 0)[0], first)
        assert not torch.equal(chunks(actor, td, 1)[0], first)
    # the samplers agree with the policy's own: use_sampler on a fresh copy gives the same chunk
    fresh = DiffusionActor(load_actor(path).policy.use_sampler("ddpm", 100))
    assert torch.equal(chunks(fresh, td, 0)[0], b)


def test_bad_sampler_requests_are_refused(tmp_path):
    with pytest.raises(ValueError, match="inference_steps must lie in 1..100, got 0"):
        tiny_dit().use_sampler("ddim", 0)
    with pytest.raises(ValueError, match="sampler must be one of"):
        tiny_dit().use_sampler("euler", 10)
    flow = save_base(tmp_path / "flow.pt", tiny_policy(), task="kinetix/cartpole_thrust")
    with pytest.raises(CheckpointError, match="applies to diffusion bases"):
        load_actor(flow, sampler=("ddpm", 100))
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--sampler", "ddpm:0"])
    assert build_parser().parse_args(["--sampler", "ddpm:100"]).sampler == ("ddpm", 100)
