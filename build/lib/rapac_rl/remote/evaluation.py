"""One evaluation cell through a policy server in wall-clock time (``python -m rapac_rl.eval --remote``)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
from torchrl.envs import EnvBase

from rapac_rl.remote.client import PolicyClient
from rapac_rl.remote.control_loop import OUTCOMES, RemoteControlLoop, RemoteEpisodeRecord
from rapac_rl.remote.trace import write_trace


def check_served(metadata: dict, cell: dict, url: str) -> None:
    """Raises ValueError unless the server serves ``cell``'s method, checkpoint file and noise scale."""
    if metadata["method"] != cell["method"]:
        raise ValueError(f"{url} serves {metadata['method']!r}, not the method {cell['method']!r}")
    expected = cell["checkpoints"].get(cell["checkpoint"])
    if expected is not None and metadata.get("checkpoint_sha256") != expected:
        raise ValueError(f"{url} serves {metadata.get('checkpoint')}, whose bytes differ from {cell['checkpoint']}")
    if metadata["noise_scale"] != cell["noise_scale"]:
        raise ValueError(f"{url} samples at noise scale {metadata['noise_scale']}, this command at "
                         f"{cell['noise_scale']} (--noise-scale, python -m rapac_rl.serve --noise-scale)")


def quantiles(values: list[float]) -> dict[str, float]:
    """Mean, median, 90th and 99th percentiles and maximum, rounded to microseconds."""
    if not values:
        return {}
    a = np.asarray(values)
    stats = {"mean": a.mean(), "p50": np.percentile(a, 50), "p90": np.percentile(a, 90),
             "p99": np.percentile(a, 99), "max": a.max()}
    return {k: round(float(v), 6) for k, v in stats.items()}


def summarize_requests(loop: RemoteControlLoop) -> dict:
    """The entries an eval record adds for a remote cell: measured delays, round trips, what went wrong."""
    requests = loop.requests
    outcomes = Counter(q.outcome for q in requests)
    jitter = [abs(p - loop.period_s) for p in loop.step_periods_s]
    return {
        "requests": len(requests),
        "measured_delays": {str(d): n for d, n in sorted(Counter(q.delay for q in requests if q.delay is not None).items())},
        **{f"{outcome}_requests": outcomes[outcome] for outcome in OUTCOMES},
        "round_trip_s": quantiles([q.round_trip_s for q in requests if q.round_trip_s is not None]),
        "server_compute_s": quantiles([q.compute_s for q in requests if q.compute_s is not None]),
        "step_period_jitter_s": quantiles(jitter),
        "overruns": loop.overruns,
    }


def evaluate_remote(cell: dict, create_env: Callable[[], EnvBase], *, trace_path: Path,
                    description: str = "episodes") -> tuple[list[RemoteEpisodeRecord], dict]:
    """Runs ``cell``'s episodes in wall-clock time through the server at ``cell["remote"]``, a control step
    every ``1 / cell["control_hz"]`` seconds; returns the episode records and the cell's extra entries.

    Writes every measured round trip to ``trace_path`` (see :mod:`rapac_rl.remote.trace`).
    """
    url = cell["remote"]
    with PolicyClient(url) as client:
        check_served(client.metadata, cell, url)
        env = create_env()
        env.set_seed(cell["seed"])
        loop = RemoteControlLoop(env, client, cell["control_hz"])
        reconnects = client.reconnects
        try:
            records = loop.run_episodes(cell["episodes"], description=description)
        finally:
            env.close(raise_if_closed=False)
        reconnects = client.reconnects - reconnects
        served = {k: client.metadata.get(k) for k in ("method", "checkpoint", "checkpoint_sha256", "noise_scale")}
    trips = [q.round_trip_s for q in loop.requests if q.round_trip_s is not None]
    write_trace(trace_path, trips, loop.period_s, remote=url, method=cell["method"])
    extra = {"served": served, **summarize_requests(loop), "reconnects": reconnects, "trace": str(trace_path)}
    return records, extra
