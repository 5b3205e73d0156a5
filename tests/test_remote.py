"""The policy server, its client and the wall-clock control loop, on loopback."""

from __future__ import annotations

import json
import threading
import time

import msgpack
import numpy as np
import pytest
import torch
from websockets.sync.client import connect

from rapac_rl.envs import make_env
from rapac_rl.methods import load_actor
from rapac_rl.policies import ChunkActor, FlowActor, FlowMixerConfig, FlowPolicy, RAPACActor, RAPACConfig
from rapac_rl.remote import PolicyClient, PolicyServer, RemoteActor, actor_metadata
from rapac_rl.remote.control_loop import RemoteControlLoop
from rapac_rl.remote.protocol import (VERSION, ChunkResponse, ErrorResponse, Hello, InferRequest, ProtocolError,
                                      decode, encode)
from rapac_rl.remote.proxy import Latency, LatencyProxy
from rapac_rl.remote.trace import trace_delay, write_trace
from rapac_rl.transforms import DelayedActionChunk

PRETRAINED = "pretrained/kinetix_cartpole_thrust/seed0"


def request(batch=1, obs_dim=3, action_dim=1, slots=4, delay=0, **kw) -> InferRequest:
    rng = np.random.default_rng(0)
    mask = np.arange(slots)[None].repeat(batch, 0) < delay
    return InferRequest(0, rng.normal(size=(batch, obs_dim)).astype(np.float32),
                        rng.normal(size=(batch, slots, action_dim)).astype(np.float32) * mask[..., None], mask,
                        np.full((batch, 1), delay, np.int64), **kw)


def pendulum_actor(kind="naive") -> FlowActor:
    torch.manual_seed(0)
    policy = FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=1))
    if kind == "rapac":
        return RAPACActor(policy, RAPACConfig(max_delay=4), noise_scale=0.0).eval()
    return FlowActor(policy, noise_scale=0.0).eval()


@pytest.fixture
def serve():
    started = []

    def start(actor, **kw):
        server = PolicyServer(actor, actor_metadata(actor), port=kw.pop("port", 0), **kw).start()
        started.append(server)
        return server

    yield start
    for server in started:
        server.stop()


# ---------------------------------------------------------------- protocol
def test_protocol_round_trips_every_message_with_dtypes_and_values():
    req = request(batch=2, delay=2, queue_actions=np.ones((2, 8, 1), np.float32), queue_mask=np.ones((2, 8), bool))
    back = decode(encode(req))
    assert isinstance(back, InferRequest) and back.id == 0
    for name in ("observation", "pending_actions", "pending_mask", "delay", "queue_actions", "queue_mask"):
        assert getattr(back, name).dtype == getattr(req, name).dtype
        np.testing.assert_array_equal(getattr(back, name), getattr(req, name))
    chunk = decode(encode(ChunkResponse(7, np.arange(12, dtype=np.float32).reshape(1, 4, 3), 0.25)))
    assert chunk.id == 7 and chunk.compute_s == 0.25 and chunk.action_chunk[0, 3].tolist() == [9.0, 10.0, 11.0]
    assert decode(encode(ErrorResponse(None, "boom"))) == ErrorResponse(None, "boom")
    assert decode(encode(Hello({"method": "rapac"}))).metadata == {"method": "rapac"}
    assert decode(encode(request())).queue_actions is None


@pytest.mark.parametrize("data, message", [
    (msgpack.packb({"v": VERSION + 1, "type": "infer"}), "version 2 is not supported"),
    (msgpack.packb({"v": VERSION, "type": "teleport"}), "unknown message type 'teleport'"),
    (msgpack.packb({"v": VERSION, "type": "chunk", "id": 1}), "lacks ['action_chunk', 'compute_s']"),
    (msgpack.packb({"v": VERSION, "type": "error", "id": 1, "error": "x", "extra": 2}), "unknown fields ['extra']"),
    (msgpack.packb({"v": VERSION, "type": "error", "id": "one", "error": "x"}), "field 'id' has type str"),
    (msgpack.packb([1, 2]), "msgpack map, got list"),
    (b"\xc1\xc1\xc1", "not a msgpack message"),
    ("text", "binary msgpack frames, got a str"),
    (msgpack.packb({"v": VERSION, "type": "chunk", "id": 1, "compute_s": 0.1, "action_chunk": {
        "__nd__": True, "dtype": "float32", "shape": [2, 2], "data": b"\0" * 3}}), "needs 16 bytes, got 3"),
    (msgpack.packb({"v": VERSION, "type": "chunk", "id": 1, "compute_s": 0.1, "action_chunk": {
        "__nd__": True, "dtype": "complex64", "shape": [1], "data": b"\0" * 8}}), "dtype='complex64'"),
])
def test_protocol_refuses_malformed_messages_naming_the_problem(data, message):
    with pytest.raises(ProtocolError, match=message.replace("[", r"\[").replace("]", r"\]")):
        decode(data)


def test_protocol_refuses_inconsistent_batches():
    with pytest.raises(ProtocolError, match="'pending_mask' has shape"):
        InferRequest(0, np.zeros((2, 3), np.float32), np.zeros((2, 4, 1), np.float32), np.zeros((3, 4), bool),
                     np.zeros((2, 1), np.int64))


# ---------------------------------------------------------------- server
def test_server_answers_bad_requests_with_errors_and_keeps_serving(serve):
    server = serve(pendulum_actor(), max_request_bytes=4096)
    with connect(server.url, proxy=None) as ws:
        assert decode(ws.recv()).metadata["max_request_bytes"] == 4096
        replies = []
        for frame in (b"garbage", encode(request(obs_dim=5)), encode(request(batch=200, slots=4)),
                      encode(ErrorResponse(3, "?")), encode(request(delay=1))):
            ws.send(frame)
            replies.append(decode(ws.recv()))
    assert [type(r).__name__ for r in replies] == ["ErrorResponse"] * 4 + ["ChunkResponse"]
    assert "not a msgpack message" in replies[0].error
    assert "observation has shape (1, 5), expected (batch, *(3,))" in replies[1].error
    assert "over the limit of 4096 bytes" in replies[2].error
    assert "answers 'infer' messages" in replies[3].error and replies[3].id == 3
    assert replies[4].action_chunk.shape == (1, 8, 1) and replies[4].compute_s > 0
    # a frame beyond websockets' own limit drops that connection only
    with connect(server.url, proxy=None, max_size=None) as ws:
        ws.recv()
        ws.send(b"\0" * (5 * 4096))
        with pytest.raises(Exception):
            ws.recv(timeout=5)
    with PolicyClient(server.url) as client:
        assert client.infer(request()).action_chunk.shape == (1, 8, 1)


@pytest.mark.parametrize("trained, kwargs", [("base", {"noise_scale": 1.0}), ("rapac", {"noise_scale": 0.0}),
                                             ("base", {"noise_scale": 1.0, "rtc": "soft"})])
def test_remote_actor_gives_the_in_process_chunk(serve, trained, kwargs):
    from rapac_rl.baselines.rtc import RTCConfig

    def build():
        rtc = RTCConfig(execute=4, mask=kwargs["rtc"]) if "rtc" in kwargs else None
        return load_actor(f"{PRETRAINED}/{trained}/final.pt", rtc=rtc, noise_scale=kwargs["noise_scale"],
                          generator=torch.Generator().manual_seed(5))

    env = make_env("kinetix/cartpole_thrust", num_envs=3).append_transform(
        DelayedActionChunk(8, 4, delay=2, alignment=build().alignment))
    env.set_seed(0)
    td = env.rollout(5, ChunkActor(build()))[..., -1].exclude("next").contiguous()  # a request step with pending actions
    server = serve(build())
    local = build()
    assert td["request"].all() and td["pending", "mask"].sum() == 6
    with PolicyClient(server.url) as client:
        remote = RemoteActor(client)
        assert set(local.in_keys) <= set(remote.in_keys)
        got = remote(td.clone())["action_chunk"]
    torch.testing.assert_close(got, local(td.clone())["action_chunk"], rtol=0, atol=0)
    assert client.metadata["method"] == {"base": "rtc" if "rtc" in kwargs else "naive", "rapac": "rapac"}[trained]


def test_client_fails_fast_while_down_and_reconnects_after_a_restart(serve):
    server = serve(pendulum_actor())
    port = server.port
    with PolicyClient(server.url, reconnect_delay_s=0.05) as client:
        assert client.infer(request()).action_chunk.shape == (1, 8, 1)
        server.stop()
        time.sleep(0.2)
        with pytest.raises(ConnectionError):
            client.submit(request()).result(5)
        serve(pendulum_actor(), port=port)
        assert client.wait_connected(5)
        assert client.infer(request()).action_chunk.shape == (1, 8, 1)
        assert client.reconnects == 1


# ---------------------------------------------------------------- control loop
def pendulum_env(alignment, delay, num_envs=2):
    env = make_env("gym/Pendulum-v1", num_envs=num_envs).append_transform(
        DelayedActionChunk(8, 4, delay=delay, alignment=alignment))
    env.set_seed(3)
    return env


@pytest.mark.parametrize("kind, alignment, delay, hz", [("naive", "request", 1, 2.5), ("rapac", "response", 3, 5)])
def test_wall_clock_loop_executes_what_the_simulated_executor_does(serve, kind, alignment, delay, hz):
    """Responses come back within one step (400 ms, 200 ms): with an expected delay of 1 they are
    installed on arrival, with 3 held until then, so both runs install every chunk at the simulated step."""
    server = serve(pendulum_actor(kind))
    steps = 12
    with PolicyClient(server.url) as client:
        loop = RemoteControlLoop(pendulum_env(alignment, delay), client, control_hz=hz, max_steps=steps)
        records = loop.run_episode()
    simulated = pendulum_env(alignment, delay).rollout(steps, ChunkActor(pendulum_actor(kind)))
    for row, record in enumerate(records):
        assert [q.outcome for q in record.requests] == ["installed"] * 3
        assert record.requests[0].delay == 0 and all(1 <= q.delay <= delay for q in record.requests[1:])
        assert record.delays == [0] + [delay] * 2 and record.starved_steps == 0
        assert record.episode_return == pytest.approx(float(simulated["next", "reward"][row].sum()), abs=1e-4)


class SlowActor(FlowActor):
    def forward(self, tensordict):
        if tensordict.get(("pending", "delay")).max() > 0:
            time.sleep(0.45)
        return super().forward(tensordict)


def test_late_responses_starve_the_executor_and_are_counted(serve):
    torch.manual_seed(0)
    server = serve(SlowActor(FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=1)), noise_scale=0.0))
    with PolicyClient(server.url) as client:
        records = RemoteControlLoop(pendulum_env("request", 2, num_envs=1), client, control_hz=20,
                                    max_steps=16).run_episode()
    (record,) = records
    # the first chunk (8 actions) runs steps 0..7; the requests at 4 and 8 come back after max_delay = 4 steps
    assert record.starved_steps == 8
    assert [(q.step, q.outcome) for q in record.requests] == [(0, "installed"), (4, "late"), (8, "late"),
                                                              (12, "unfinished")]
    assert record.requests[1].round_trip_s > 0.4


def test_loop_survives_a_server_restart_and_records_it(serve):
    server = serve(pendulum_actor())
    port = server.port

    def restart():
        time.sleep(0.5)
        server.stop()
        time.sleep(0.4)
        serve(pendulum_actor(), port=port)

    with PolicyClient(server.url, reconnect_delay_s=0.05) as client:
        loop = RemoteControlLoop(pendulum_env("request", 1, num_envs=1), client, control_hz=20, max_steps=40)
        thread = threading.Thread(target=restart)
        thread.start()
        (record,) = loop.run_episode()
        thread.join()
    # steps 10-18 fall in the 0.4 s without a server: requests there are lost, later ones installed again
    assert record.length == 40 and record.reconnects == 1
    assert record.count("lost") >= 1 and record.starved_steps > 0
    assert any(q.outcome == "installed" and q.step >= 20 for q in record.requests)


def test_recorded_trace_replays_the_measured_delay_in_simulation(serve, tmp_path):
    server = serve(pendulum_actor())
    proxy = LatencyProxy(server.host, server.port, Latency(0.06)).start()
    try:
        with PolicyClient(proxy.url) as client:
            (record,) = RemoteControlLoop(pendulum_env("request", 3, num_envs=1), client, control_hz=10,
                                          max_steps=24).run_episode()
    finally:
        proxy.stop()
    later = [q for q in record.requests if q.step > 0]
    trips = [q.round_trip_s for q in later]
    assert len(trips) == 5 and all(t >= 0.12 for t in trips)  # two one-way delays of 60 ms
    path = write_trace(tmp_path / "trace.json", trips, 0.1)
    assert json.loads(path.read_text())["round_trips_s"] == trips
    replayed = trace_delay(path)
    # a round trip of r seconds is ceil(r / period) steps, what the loop measured, unless a step of the
    # loop ran late around that request (a loaded machine): then the two differ by a step
    mismatches = [(s, q.delay) for s, q in zip(replayed.steps.tolist(), later) if s != q.delay]
    assert len(mismatches) <= 1 and all(abs(d - s) == 1 for s, d in mismatches), mismatches
    env = make_env("gym/Pendulum-v1").append_transform(DelayedActionChunk(8, 4, delay=replayed))
    env.set_seed(0)
    rollout = env.rollout(40, ChunkActor(pendulum_actor()))
    simulated = rollout["pending", "delay"][rollout["request"]].tolist()
    assert simulated[0] == 0 and set(simulated[1:]) <= set(replayed.steps.tolist()) and min(simulated[1:]) >= 2


# ---------------------------------------------------------------- eval --remote
def test_eval_remote_writes_records_with_measured_delays_and_a_trace(serve, tmp_path):
    from rapac_rl.cli.eval import build_parser, main, plan
    from rapac_rl.results import ResultStore

    actor = load_actor(f"{PRETRAINED}/base/final.pt", noise_scale=1.0)  # the task's
    server = serve(actor)
    args = ["--task", "kinetix/cartpole_thrust", "--checkpoints", "pretrained", "--delays", "1", "--episodes", "2",
            "--num-envs", "2", "--control-hz", "30", "--remote", server.url, "--out", str(tmp_path)]
    assert main(args) == 0
    (record,) = json.loads((tmp_path / "results.json").read_text())
    assert record["method"] == "naive" and record["delay"] == 1 and record["episodes"] == 2
    assert record["served"]["checkpoint_sha256"] == actor_metadata(actor)["checkpoint_sha256"]
    outcomes = sum(record[f"{o}_requests"] for o in ("installed", "late", "lost", "error", "unfinished"))
    assert outcomes == record["requests"] > 1
    # every installed request has its measured delay; a late one only if it came back before the next request
    assert record["installed_requests"] <= sum(record["measured_delays"].values()) \
        <= record["installed_requests"] + record["late_requests"]
    assert record["measured_delays"]["0"] == 1  # the episode's first request
    trace = json.loads((tmp_path / "traces" / "kinetix_cartpole_thrust_naive_d1_seed0.json").read_text())
    assert len(trace["round_trips_s"]) >= record["installed_requests"]
    assert trace["control_period_s"] == pytest.approx(1 / 30)
    with pytest.raises(SystemExit, match="serves 'naive', not the method 'rapac'"):
        main([*args, "--methods", "rapac"])
    # a served cell is not the simulated cell of the same settings, nor the served one at another rate
    store = ResultStore(tmp_path / "results.json")
    simulated = [a for a in args if a not in ("--remote", server.url)] + ["--methods", "naive"]
    (cell,) = plan(build_parser().parse_args(simulated)).cells
    assert cell["remote"] is None and store.find(cell) is None
    assert [names for _, names in store.variants(cell)] == [["remote", "control_hz"]]
    (cell,) = plan(build_parser().parse_args([*args, "--control-hz", "20"])).cells
    assert store.find(cell) is None and [names for _, names in store.variants(cell)] == [["control_hz"]]
    (cell,) = plan(build_parser().parse_args(args)).cells
    assert store.find(cell) == record


def test_loop_refuses_an_executor_that_does_not_fit_the_served_policy(serve):
    server = serve(pendulum_actor("rapac"))  # response-aligned, 4 pending slots
    with PolicyClient(server.url) as client:
        with pytest.raises(ValueError, match="alignment='response' but the executor has alignment='request'"):
            RemoteControlLoop(pendulum_env("request", 1), client)
        env = make_env("gym/Pendulum-v1").append_transform(DelayedActionChunk(8, 6, delay=5, alignment="response"))
        with pytest.raises(ValueError, match="delays up to 5, but the served policy takes at most 4 pending"):
            RemoteControlLoop(env, client)


def test_proxy_delays_each_direction_and_keeps_order_under_jitter(serve):
    server = serve(pendulum_actor())
    proxy = LatencyProxy(server.host, server.port, Latency(0.02, 0.015, "normal"), seed=1).start()
    try:
        with PolicyClient(proxy.url) as client:
            client.wait_connected(5)
            futures = [client.submit(request(delay=d % 5)) for d in range(20)]
            replies = [f.result(10) for f in futures]
    finally:
        proxy.stop()
    # a reordered byte would corrupt the websocket frames: 20 intact replies under jitter show the order is kept
    assert [r.action_chunk.shape for r in replies] == [(1, 8, 1)] * 20
    assert np.median([r.round_trip_s for r in replies]) > 0.03  # two one-way delays of mean 20 ms
    with pytest.raises(ValueError, match="distribution must be one of"):
        Latency(0.01, 0.01, "gamma")
    with pytest.raises(ValueError, match="delay_s must be a finite number >= 0, got -1"):
        Latency(-1)


def test_serve_and_proxy_commands_refuse_bad_arguments(tmp_path, capsys):
    from rapac_rl.cli.latency_proxy import main as proxy_main
    from rapac_rl.serve import main as serve_main

    with pytest.raises(SystemExit, match="--checkpoint .*nope.pt is not a file"):
        serve_main(["--checkpoint", str(tmp_path / "nope.pt")])
    with pytest.raises(SystemExit, match="--target must be HOST:PORT, got '8000'"):
        proxy_main(["--target", "8000"])
    with pytest.raises(SystemExit, match="jitter_s must be a finite number >= 0"):
        proxy_main(["--target", "127.0.0.1:8000", "--jitter-ms", "-3"])


def test_eval_remote_names_an_unreachable_server_and_refuses_bad_flags(tmp_path):
    from rapac_rl.cli.eval import main

    args = ["--task", "kinetix/cartpole_thrust", "--remote", "ws://127.0.0.1:9", "--out", str(tmp_path)]
    with pytest.raises(SystemExit, match="error: --remote ws://127.0.0.1:9: could not connect"):
        main(args)
    with pytest.raises(SystemExit, match=r"error: --control-hz must be a finite number > 0, got 0.0$"):
        main([*args, "--control-hz", "0"])
    with pytest.raises(SystemExit, match="error: --remote runs one control loop in this process; --workers must be 1, got 2"):
        main([*args, "--workers", "2"])
    with pytest.raises(SystemExit, match="error: --ablation runs several methods"):
        main([*args, "--ablation", "--delays", "0-2"])
