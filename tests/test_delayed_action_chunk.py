"""The executor against an independent reference loop written from DESIGN.md's timeline."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torchrl.envs import Compose, InitTracker, Transform, TransformedEnv
from torchrl.envs.utils import check_env_specs
from torchrl.modules import MultiStepActorWrapper

from counting_env import CountingChunkPolicy, CountingEnv, chunk_policy
from rapac_rl.policies import ChunkActor
from rapac_rl.transforms import DelayedActionChunk, FixedDelay, LastDelay, OracleDelay, QuantileDelay, UniformDelay


def make_actor(horizon: int) -> ChunkActor:
    return ChunkActor(CountingChunkPolicy(horizon))


def rollout(H, K, delay, alignment, steps=60, num_envs=3, seed=0, min_len=3, max_len=20, estimator=None):
    env = TransformedEnv(
        CountingEnv(num_envs, min_len=min_len, max_len=max_len),
        DelayedActionChunk(H, K, delay, alignment=alignment, estimator=estimator),
    )
    env.set_seed(seed)
    return env.rollout(steps, make_actor(H), break_when_any_done=False)


def reference(data, H, K, d_max, alignment):
    """Replays the timeline for each env from the observations and the announced delays.

    Where the executor estimates delays, the announced delay is the estimate ``e`` and
    ``("executor", "delay")`` the true ``d``: the response is installed at ``t + max(d, e)``
    as chunk[max(d - e, 0):] (response alignment) or chunk[max(d, e):] (request alignment).

    Returns the expected request flags, pending actions and masks, and executed actions.
    """
    obs, delays = data["observation"], data["pending", "delay"].squeeze(-1)
    true_delays = data.get(("executor", "delay"), data["pending", "delay"]).squeeze(-1)
    num_envs, steps = obs.shape[:2]
    expected = {
        "request": torch.zeros(num_envs, steps, dtype=torch.bool),
        "pending": torch.zeros(num_envs, steps, d_max, 2, dtype=torch.float64),
        "mask": torch.zeros(num_envs, steps, d_max, dtype=torch.bool),
        "executed": torch.zeros(num_envs, steps, 2, dtype=torch.float64),
        "starved": torch.zeros(num_envs, steps, dtype=torch.int64),
    }
    for i in range(num_envs):
        t, queue, inflight, last, starved = 0, [], None, torch.zeros(2, dtype=torch.float64), 0
        for g in range(steps):
            assert obs[i, g, 0] == t, "the env's own step count must follow the reference's"
            if inflight is not None and inflight[0] == t:
                queue, inflight = inflight[1], None
            if t % K == 0:
                d, d_true = int(delays[i, g]), int(true_delays[i, g])
                if t == 0:
                    assert d == d_true == 0, "the first request after a reset has delay 0"
                pending = [queue[j] if j < len(queue) else (queue[-1] if queue else last) for j in range(d)]
                expected["request"][i, g] = True
                for j, a in enumerate(pending):
                    expected["pending"][i, g, j] = a
                    expected["mask"][i, g, j] = True
                td = data[i, g].select("observation", ("pending", "mask")).unsqueeze(0).clone()
                td["pending", "mask"] = expected["mask"][i, g].unsqueeze(0)
                chunk = list(chunk_policy(td, H)["action_chunk"][0])
                offset = max(d_true - d, 0) if alignment == "response" else max(d_true, d)
                aligned = chunk[offset:]
                if max(d, d_true) == 0:
                    queue = aligned
                else:
                    inflight = (t + max(d, d_true), aligned)
            if queue:
                last = queue.pop(0)
            else:
                starved += 1
            expected["executed"][i, g] = last
            expected["starved"][i, g] = starved
            if data["next", "done"][i, g]:
                t, queue, inflight, last, starved = 0, [], None, torch.zeros(2, dtype=torch.float64), 0
            else:
                t += 1
    return expected


def check_against_reference(data, H, K, d_max, alignment):
    exp = reference(data, H, K, d_max, alignment)
    torch.testing.assert_close(data["request"].squeeze(-1), exp["request"])
    request = exp["request"]
    torch.testing.assert_close(data["pending", "mask"][request], exp["mask"][request])
    torch.testing.assert_close(data["pending", "actions"][request], exp["pending"][request])
    torch.testing.assert_close(data["next", "executed_action"], exp["executed"])
    torch.testing.assert_close(data["next", "received"], exp["executed"], msg="the base env got another action")
    torch.testing.assert_close(data["next", "executor", "starved_steps"].squeeze(-1), exp["starved"])
    # at a request, the queue's valid head is the pending actions (pending repeats the last
    # action where the queue runs short)
    held = (data["queue", "mask"][request][:, :d_max] & exp["mask"][request]).unsqueeze(-1)
    queue = data["queue", "actions"][request][:, :d_max]
    torch.testing.assert_close(queue * held, exp["pending"][request] * held)


@pytest.mark.parametrize("alignment", ["response", "request"])
@pytest.mark.parametrize("H,K", [(8, 4), (16, 8)])
def test_fixed_delays_match_reference(H, K, alignment):
    for d in range(K + 1):
        data = rollout(H, K, d, alignment, steps=70)
        assert data["next", "done"].any(), "episodes must end inside the rollout"
        check_against_reference(data, H, K, K, alignment)
        later = data["request"].squeeze(-1) & (data["executor", "step"].squeeze(-1) > 0)
        assert (data["pending", "delay"].squeeze(-1)[later] == d).all()


@pytest.mark.parametrize("alignment", ["response", "request"])
@pytest.mark.parametrize("H,K", [(8, 4), (16, 8)])
def test_random_delays_match_reference(H, K, alignment):
    data = rollout(H, K, UniformDelay(0, K), alignment, steps=120, num_envs=4, min_len=10, max_len=50)
    delays = data["pending", "delay"][data["request"] & (data["executor", "step"] > 0)]
    assert len(delays.unique()) > 2, "random delays must vary"
    check_against_reference(data, H, K, K, alignment)


def test_starvation_repeats_last_action_and_is_counted():
    # request alignment with K == H leaves the queue empty while the next chunk is in flight
    data = rollout(8, 8, 3, "request", steps=40, min_len=40, max_len=40)
    check_against_reference(data, 8, 8, 8, "request")
    starved = data["next", "executor", "starved_steps"][:, -1]
    assert (starved > 0).all()


@settings(max_examples=25, deadline=None)
@given(
    K=st.integers(1, 8),
    extra=st.integers(0, 8),
    data=st.data(),
)
def test_property_matches_reference(K, extra, data):
    H = K + extra
    d_lo = data.draw(st.integers(0, K))
    d_hi = data.draw(st.integers(d_lo, K))
    alignment = data.draw(st.sampled_from(["response", "request"]))
    seed = data.draw(st.integers(0, 2**16))
    out = rollout(H, K, UniformDelay(d_lo, d_hi), alignment, steps=40, seed=seed)
    check_against_reference(out, H, K, K, alignment)


def test_synchronous_request_alignment_equals_multistep_actor_wrapper():
    H, K = 8, 4
    delayed = rollout(H, K, 0, "request", steps=60)
    env = TransformedEnv(CountingEnv(3), InitTracker())
    env.set_seed(0)
    actor = MultiStepActorWrapper(CountingChunkPolicy(H), n_steps=H, replan_interval=K)
    sync = env.rollout(60, actor, break_when_any_done=False)
    torch.testing.assert_close(delayed["next", "executed_action"], sync["action"])
    torch.testing.assert_close(delayed["next", "received"], sync["next", "received"])


def test_check_env_specs_and_seeded_delays():
    env = TransformedEnv(CountingEnv(2), DelayedActionChunk(8, 4, UniformDelay(0, 4)))
    check_env_specs(env, seed=0)
    runs = []
    for _ in range(2):
        env.set_seed(3)
        runs.append(env.rollout(80, make_actor(8), break_when_any_done=False)["pending", "delay"])
    torch.testing.assert_close(runs[0], runs[1])
    env.set_seed(4)
    other = env.rollout(80, make_actor(8), break_when_any_done=False)["pending", "delay"]
    assert not torch.equal(runs[0], other)


def test_fixed_delay_keeps_pending_shape_of_max_delay():
    env = TransformedEnv(CountingEnv(2), DelayedActionChunk(8, 4, FixedDelay(2), max_delay=3))
    td = env.reset()
    assert td["pending", "actions"].shape == (2, 3, 2)
    assert td["pending", "mask"].shape == (2, 3)
    assert td["request"].all() and (td["pending", "delay"] == 0).all()


class AddResidual(Transform):
    """A stand-in for a per-step corrector: it shifts the executor's action by its chunk index."""

    def _inv_call(self, td):
        return td.set("action", td["action"] + 1000 * td["executed_index"])


def test_per_step_corrector_composes_with_executor():
    H, K = 8, 4
    env = TransformedEnv(CountingEnv(2), Compose(AddResidual(), DelayedActionChunk(H, K, 2)))
    env.set_seed(0)
    plain = rollout(H, K, 2, "response", steps=30, num_envs=2)
    data = env.rollout(30, make_actor(H), break_when_any_done=False)
    index = data["executor", "chunk_index"]
    # the head's index is what the corrector saw; the env and executed_action see the sum
    torch.testing.assert_close(data["next", "executed_action"], data["next", "received"])
    torch.testing.assert_close(data["next", "executed_action"] - 1000 * index.double(),
                               plain["next", "executed_action"])


# ---------------------------------------------------------------- delay estimation
PUBLIC = ["request", ("pending", "actions"), ("pending", "mask"), ("pending", "delay"), ("queue", "actions"),
          ("queue", "mask"), ("next", "executed_action"), ("next", "received"), ("executor", "chunk_index"),
          ("next", "executor", "starved_steps")]


@pytest.mark.parametrize("alignment", ["response", "request"])
def test_exact_estimate_reproduces_the_executor_without_estimator(alignment):
    plain = rollout(8, 4, UniformDelay(0, 4), alignment, steps=120, num_envs=4, min_len=10, max_len=50)
    oracle = rollout(8, 4, UniformDelay(0, 4), alignment, steps=120, num_envs=4, min_len=10, max_len=50,
                     estimator=OracleDelay())
    for key in PUBLIC:
        torch.testing.assert_close(oracle[key], plain[key], msg=f"{key} differs")
    torch.testing.assert_close(oracle["executor", "delay"], oracle["pending", "delay"])


@pytest.mark.parametrize("alignment", ["response", "request"])
@pytest.mark.parametrize("estimator", [OracleDelay(bias=-1), OracleDelay(bias=1), OracleDelay(noise=1.5),
                                       LastDelay(initial=2), QuantileDelay(0.75, window=3)], ids=repr)
def test_estimated_delays_match_reference(alignment, estimator):
    data = rollout(8, 4, UniformDelay(0, 4), alignment, steps=150, num_envs=4, min_len=20, max_len=60,
                   estimator=estimator)
    requests = data["request"] & (data["executor", "step"] > 0)
    error = data["pending", "delay"][requests] - data["executor", "delay"][requests]
    assert (error != 0).any(), "the rollout must have mis-estimated delays"
    check_against_reference(data, 8, 4, 4, alignment)


def test_early_response_is_held_until_its_estimated_step():
    # true d = 1, announced d_hat = 3: the response is installed at t + 3, as with d = 3
    held = rollout(8, 4, 1, "response", steps=40, min_len=40, max_len=40, estimator=OracleDelay(bias=2))
    late_known = rollout(8, 4, 3, "response", steps=40, min_len=40, max_len=40)
    for key in PUBLIC:
        torch.testing.assert_close(held[key], late_known[key], msg=f"{key} differs")
    # the chunk requested at t = 4 encodes its request step (100 * 4) and runs from t = 7 on
    executed = held["next", "executed_action"][0, :, 0]
    assert executed[4:7].tolist() == [4.0 + 0.001 * 0, 5.0, 6.0]
    assert executed[7:11].tolist() == pytest.approx([400.003, 401.003, 402.003, 403.003])


@pytest.mark.parametrize("alignment,first", [("response", 402.001), ("request", 403.001)])
def test_late_response_drops_the_elapsed_steps_of_its_chunk(alignment, first):
    # true d = 3, announced d_hat = 1: steps 5 and 6 go on with the old queue, and the
    # chunk requested at t = 4 runs from t = 7 on with the entries for t = 5, 6 dropped
    data = rollout(8, 4, 3, alignment, steps=40, min_len=40, max_len=40, estimator=OracleDelay(bias=-2))
    executed = data["next", "executed_action"][0, :, 0]
    old = executed[4].item()
    assert executed[5:7].tolist() == pytest.approx([old + 1, old + 2]), "the old queue goes on while late"
    assert executed[7:9].tolist() == pytest.approx([first, first + 1])
    assert (data["pending", "delay"][0, 4] == 1).all() and (data["executor", "delay"][0, 4] == 3).all()
    index = data["executor", "chunk_index"][0, 7].item()
    assert index == (2 if alignment == "response" else 3), "the queue head's index in its chunk"


def test_measured_delays_of_the_episode_feed_the_estimator():
    data = rollout(8, 4, UniformDelay(0, 4), "response", steps=150, num_envs=3, min_len=10, max_len=30,
                   estimator=LastDelay(initial=4))
    check_against_reference(data, 8, 4, 4, "response")
    for i in range(3):
        request = (data["request"][i] & (data["executor", "step"][i] > 0)).squeeze(-1)
        true, estimate = data["executor", "delay"][i, request, 0], data["pending", "delay"][i, request, 0]
        steps = data["executor", "step"][i, request, 0]
        # a request is measured by the next request of its episode; the estimate is the last measurement
        measured = [int(true[j]) for j in range(len(steps) - 1) if steps[j + 1] == steps[j] + 4]
        expected, last = [], 4
        for j in range(len(steps)):
            last = 4 if steps[j] == 4 else last
            expected.append(last)
            if j + 1 < len(steps) and steps[j + 1] == steps[j] + 4:
                last = int(true[j])
        assert estimate.tolist() == expected
        assert len(measured) > 5 and (steps == 4).sum() > 1, "several episodes with measurements"
