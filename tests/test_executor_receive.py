"""DelayedActionChunk.receive: responses handed over when they arrive are installed as the executor's own."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import step_mdp

from counting_env import CountingChunkPolicy, CountingEnv
from rapac_rl.policies import ChunkActor
from rapac_rl.transforms import DelayedActionChunk, FixedDelay, OracleDelay

H, K, STEPS = 8, 4, 30
KEYS = [("next", "executed_action"), "request", ("pending", "actions"), ("pending", "mask"), ("pending", "delay"),
        ("queue", "actions"), ("queue", "mask"), ("next", "executor", "starved_steps")]


def env_with(executor: DelayedActionChunk) -> TransformedEnv:
    env = TransformedEnv(CountingEnv(3, min_len=STEPS + 1, max_len=STEPS + 1), executor)
    env.set_seed(0)
    return env


def driven_by_arrivals(true_delay: int, announced: int, alignment: str) -> list:
    """The executor told ``announced``, each response handed over ``true_delay`` steps after its request."""
    executor = DelayedActionChunk(H, K, announced, alignment=alignment)
    env, policy = env_with(executor), CountingChunkPolicy(H)
    td, due, steps = env.reset(), {}, []
    for step in range(STEPS):
        if step in due:
            executor.receive(td, due.pop(step), true_delay)
        if td["request"].any():
            chunk = policy(td.clone())["action_chunk"]
            delay = 0 if step == 0 else true_delay  # the episode's first request is served at delay 0
            if delay == 0:
                executor.receive(td, chunk, 0)
            else:
                due[step + delay] = chunk
        record = td.clone()
        td.set("request", torch.zeros_like(td["request"]))
        td = env.step(td)
        steps.append(record.set("next", td["next"].clone()))
        td = step_mdp(td)
    return steps


@pytest.mark.parametrize("alignment", ["response", "request"])
@pytest.mark.parametrize("true_delay,announced", [(2, 2), (1, 3), (3, 1), (4, 0), (0, 4)])
def test_arrivals_reproduce_the_executor_in_estimator_mode(true_delay, announced, alignment):
    # the same timeline simulated: true delays from the delay model, the policy told the estimate
    estimator = OracleDelay(bias=announced - true_delay)
    simulated = env_with(DelayedActionChunk(H, K, FixedDelay(true_delay), alignment=alignment, estimator=estimator))
    expected = simulated.rollout(STEPS, ChunkActor(CountingChunkPolicy(H)))
    steps = driven_by_arrivals(true_delay, announced, alignment)
    for key in KEYS:
        got = torch.stack([s[key] for s in steps], 1)
        # the simulated executor installs the first chunk inside step 0, the arrival before it
        start = 1 if key[0] == "queue" else 0
        torch.testing.assert_close(got[:, start:], expected[key][:, start:], msg=f"{key} differs")


def counted_chunk(start: float) -> torch.Tensor:
    return (torch.arange(H, dtype=torch.float64) + start).view(1, H, 1).expand(3, H, 2)


def step_without_request(env, td):
    return env.step(td.set("request", torch.zeros_like(td["request"])))


@pytest.mark.parametrize("alignment,first", [("response", 0), ("request", 3)])
def test_a_held_response_is_installed_at_its_announced_step(alignment, first):
    executor = DelayedActionChunk(H, K, 3, alignment=alignment)
    env = env_with(executor)
    td = executor.receive(env.reset(), counted_chunk(0), 0)  # the first chunk runs 0, 1, 2, ...
    for _ in range(K + 1):  # steps 0..4; the request at t = 4 is announced at d_hat = 3
        td = step_mdp(step_without_request(env, td))
    executor.receive(td, counted_chunk(100), 1)  # its response, one step after it
    executed = []
    for _ in range(3):  # steps 5, 6 and 7 = 4 + 3
        td = step_without_request(env, td)
        executed.append(td["next", "executed_action"][0, 0].item())
        td = step_mdp(td)
    assert executed == [5.0, 6.0, 100.0 + first]


def test_receive_refuses_a_delay_beyond_max_delay():
    executor = DelayedActionChunk(H, K, 2)
    td = env_with(executor).reset()
    with pytest.raises(ValueError, match=r"delay must lie in \[0, max_delay=4\], got \[5, 5, 5\]"):
        executor.receive(td, torch.zeros(3, H, 2), 5)
