"""Every bad input to the executor fails with an error naming the bad value."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import TransformedEnv

from counting_env import CountingEnv
from rapac_rl.transforms import DelayedActionChunk, DelayModel, FixedDelay, TraceDelay, UniformDelay


def test_execute_over_horizon():
    with pytest.raises(ValueError, match=r"execute must be an integer in \[1, horizon=4\], got execute=5"):
        DelayedActionChunk(4, 5, 0)


def test_max_delay_over_execute():
    with pytest.raises(ValueError, match=r"max_delay=5"):
        DelayedActionChunk(8, 4, 0, max_delay=5)


def test_delay_model_over_max_delay():
    with pytest.raises(ValueError, match=r"UniformDelay\(0, 4\).*up to 4, over max_delay=3"):
        DelayedActionChunk(8, 4, UniformDelay(0, 4), max_delay=3)
    with pytest.raises(ValueError, match=r"FixedDelay\(5\).*over max_delay=4"):
        DelayedActionChunk(8, 4, 5)


def test_bad_alignment_and_delays():
    with pytest.raises(ValueError, match="alignment=.sideways."):
        DelayedActionChunk(8, 4, 0, alignment="sideways")
    with pytest.raises(ValueError, match="d=-1"):
        FixedDelay(-1)
    with pytest.raises(ValueError, match="lo=3, hi=1"):
        UniformDelay(3, 1)
    with pytest.raises(ValueError, match="-0.5"):
        TraceDelay([0.1, -0.5], control_period_s=0.05)
    with pytest.raises(TypeError, match="2.5"):
        DelayedActionChunk(8, 4, 2.5)


class LyingDelay(DelayModel):
    """Claims delays up to 2 but samples 7."""

    max_value = 2

    def sample(self, n, generator):
        return torch.full((n,), 7)


def env_with(transform):
    env = TransformedEnv(CountingEnv(3), transform)
    env.set_seed(0)
    return env


def chunk(num_envs=3, horizon=8, value=1.0):
    return torch.full((num_envs, horizon, 2), value, dtype=torch.float64)


def run_steps(env, chunks):
    td = env.reset()
    for c in chunks:
        if c is not None:
            td.set("action_chunk", c)
        else:
            td.pop("action_chunk", None)
        td = env.step(td)["next"].exclude("reward", "done", "terminated", "truncated")
    return td


def test_sampled_delay_over_max_delay():
    env = env_with(DelayedActionChunk(8, 4, LyingDelay()))
    with pytest.raises(ValueError, match=r"sampled a delay of 7 steps, outside \[0, max_delay=4\]"):
        run_steps(env, [chunk()] * 4)


def test_chunk_of_wrong_shape():
    env = env_with(DelayedActionChunk(8, 4, 2))
    with pytest.raises(ValueError, match=r"shape \(3, 6, 2\), expected \(3, 8, 2\)"):
        run_steps(env, [chunk(horizon=6)])


def test_non_finite_chunk_names_env():
    env = env_with(DelayedActionChunk(8, 4, 2))
    bad = chunk()
    bad[1, 3, 0] = float("nan")
    with pytest.raises(ValueError, match=r"non-finite values \(NaN or inf\) at env indices \[1\]$"):
        run_steps(env, [bad])


def test_non_finite_chunk_on_an_unbatched_env_names_no_indices():
    from rapac_rl.envs import make_env

    env = make_env("gym/Pendulum-v1").append_transform(DelayedActionChunk(8, 4, 2))
    td = env.reset()
    td["action_chunk"] = torch.full((8, 1), float("nan"))
    with pytest.raises(ValueError) as error:
        env.step(td)
    assert str(error.value) == "'action_chunk' has non-finite values (NaN or inf)"


def test_non_finite_chunk_on_a_row_without_request_is_ignored():
    env = env_with(DelayedActionChunk(8, 4, 2))
    bad = chunk()
    bad[:, 0, 0] = float("inf")
    run_steps(env, [chunk(), bad, bad, bad])


def test_missing_chunk_on_request_step():
    env = env_with(DelayedActionChunk(8, 4, 2))
    with pytest.raises(KeyError, match=r"'action_chunk' is missing at a request step .*\[0, 1, 2\]"):
        run_steps(env, [None])


def test_trace_delay_rounds_up_to_control_steps():
    trace = TraceDelay([0.0, 0.05, 0.051, 0.149], control_period_s=0.05)
    assert trace.steps.tolist() == [0, 1, 2, 3]
    draws = trace.sample(2000, torch.Generator().manual_seed(0))
    assert set(draws.tolist()) == {0, 1, 2, 3}
