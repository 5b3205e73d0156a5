"""What serving a policy costs: per-request overhead on loopback, and the control loop's timing at 30 Hz.

1. Per-request overhead of the server path over calling the actor in process: a
   ``python -m rapac_rl.serve`` process serves the shipped RAPAC-DP checkpoint of
   kinetix/cartpole_thrust (H = 8, A = 6, d_max = 4) on loopback, no injected latency; the
   client sends the same request (one observation of 108, 4 pending slots) ``--requests``
   times, one at a time. The overhead of a request is its round trip minus the compute
   time the server reports for it (serialisation, websocket framing, loopback, both event
   loops). The in-process call of the same actor is timed on the same request.
   Target: median overhead <= 2 ms per request at batch 1.
2. The control loop's timing error: :class:`rapac_rl.remote.RemoteControlLoop` steps
   kinetix/cartpole_thrust (one env) at 30 Hz with chunks from that server (expected
   delay 1, request alignment off: RAPAC-DP's response alignment) for ``--steps`` control
   steps; the jitter of a step is ``|period - 1/30 s|`` between consecutive env steps.
   Target: 99th percentile <= 2 ms. Run as started and again with the loop under
   ``SCHED_FIFO`` (``realtime_priority=10``, where the process may).

Run: python benchmarks/remote_overhead.py [--requests 300 --steps 900 --batches 1,25]
On a loaded machine, ``chrt -f 10 python benchmarks/remote_overhead.py`` runs the client, its
threads and the server it starts under ``SCHED_FIFO``: the cost of the path itself, without
the waits for a free core.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from rapac_rl.envs import make_env
from rapac_rl.methods import load_actor
from rapac_rl.remote import PolicyClient
from rapac_rl.remote.actor import build_request
from rapac_rl.remote.control_loop import RemoteControlLoop
from rapac_rl.transforms import DelayedActionChunk

CHECKPOINT = Path("pretrained/kinetix_cartpole_thrust/seed0/rapac/final.pt")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def request_td(batch: int):
    env = make_env("kinetix/cartpole_thrust", num_envs=batch).append_transform(
        DelayedActionChunk(8, 4, delay=2, alignment="response"))
    env.set_seed(0)
    td = env.reset()
    td["pending", "mask"][..., :2] = True
    td["pending", "delay"][:] = 2
    return td


def percentiles(values) -> str:
    a = np.asarray(values) * 1e3
    return (f"median {np.percentile(a, 50):7.3f}  p90 {np.percentile(a, 90):7.3f}  p99 {np.percentile(a, 99):7.3f}  "
            f"max {a.max():7.3f} ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--requests", type=int, default=300, help="requests per batch size (default: %(default)s)")
    parser.add_argument("--steps", type=int, default=900, help="control steps of the 30 Hz loop (default: %(default)s)")
    parser.add_argument("--batches", default="1,25", help="request batch sizes (default: %(default)s)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    port = free_port()
    server = subprocess.Popen([sys.executable, "-m", "rapac_rl.serve", "--checkpoint", str(CHECKPOINT),
                               "--port", str(port)], stdout=subprocess.DEVNULL, env={**os.environ})
    try:
        with PolicyClient(f"ws://127.0.0.1:{port}", connect_timeout_s=120) as client:
            metadata = client.metadata
            actor = load_actor(CHECKPOINT, noise_scale=metadata["noise_scale"])
            policy = {os.SCHED_OTHER: "default", os.SCHED_FIFO: "SCHED_FIFO"}.get(os.sched_getscheduler(0), "other")
            print(f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} cores; "
                  f"this process (and the server it starts) under {policy} scheduling")
            print(f"{metadata['method']} from {CHECKPOINT}, H={metadata['horizon']}, A={metadata['action_dim']}, "
                  f"served on loopback by a separate process, {args.requests} requests per batch size")
            for batch in [int(b) for b in args.batches.split(",")]:
                td = request_td(batch)
                request = build_request(td, metadata)
                local, trips, overhead = [], [], []
                for i in range(args.requests + 10):
                    start = time.perf_counter()
                    actor(td.clone())
                    elapsed = time.perf_counter() - start
                    reply = client.infer(request)
                    if i >= 10:  # warm-up
                        local.append(elapsed)
                        trips.append(reply.round_trip_s)
                        overhead.append(reply.round_trip_s - reply.compute_s)
                print(f"batch {batch:3d}  in-process call     : {percentiles(local)}")
                print(f"batch {batch:3d}  remote round trip   : {percentiles(trips)}")
                print(f"batch {batch:3d}  overhead (rtt - server compute): {percentiles(overhead)}"
                      + ("   (target: median <= 2 ms)" if batch == 1 else ""))
            for priority in (None, 10):
                env = make_env("kinetix/cartpole_thrust").append_transform(
                    DelayedActionChunk(8, 4, delay=1, alignment=metadata["alignment"]))
                env.set_seed(0)
                loop = RemoteControlLoop(env, client, control_hz=30, realtime_priority=priority)
                scheduling = "scheduling as started" if priority is None else f"loop under SCHED_FIFO priority {priority}"
                try:
                    while len(loop.step_periods_s) < args.steps:
                        loop.run_episode()
                except PermissionError as err:
                    print(f"30 Hz control loop, {scheduling}: not run ({err})")
                    continue
                periods = np.asarray(loop.step_periods_s[: args.steps])
                print(f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
                delays = [q.delay for q in loop.requests if q.step > 0]
                print(f"30 Hz control loop, {scheduling}, {len(periods)} steps, remote {metadata['method']}: "
                      f"mean period {periods.mean() * 1e3:.3f} ms, {loop.overruns} overruns, measured delays "
                      f"{dict(sorted((d, delays.count(d)) for d in set(delays) if d is not None))}")
                print(f"  step-period jitter |period - 33.333 ms|: {percentiles(np.abs(periods - 1 / 30))}"
                      "   (target: p99 <= 2 ms)")
    finally:
        server.terminate()
        server.wait(10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
