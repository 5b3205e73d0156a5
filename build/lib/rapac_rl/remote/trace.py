"""Measured round trips on disk, and their replay in simulation with :class:`~rapac_rl.transforms.TraceDelay`."""

from __future__ import annotations

import json
import math
from pathlib import Path

from rapac_rl.atomic_files import atomic_write
from rapac_rl.transforms import TraceDelay

FORMAT = "rapac_rl.latency_trace/1"


def write_trace(path: str | Path, round_trips_s: list[float], control_period_s: float, **meta) -> Path:
    """Writes measured round trips (seconds) and the control period they were measured at, atomically.

    Examples:
        >>> import tempfile
        >>> path = write_trace(tempfile.mkdtemp() + "/trace.json", [0.030, 0.041, 0.102], 1 / 30, link="loopback")
        >>> trace_delay(path).steps.tolist(), trace_delay(path, max_delay=3).steps.tolist()
        ([1, 2, 4], [1, 2, 3])
    """
    bad = [x for x in round_trips_s if not (math.isfinite(x) and x >= 0)]
    if bad:
        raise ValueError(f"round trips must be finite and >= 0 seconds, got {bad[0]!r}")
    path = Path(path)
    data = {"format": FORMAT, "control_period_s": control_period_s, "round_trips_s": list(map(float, round_trips_s)),
            **meta}
    with atomic_write(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1))
    return path


def read_trace(path: str | Path) -> dict:
    """A trace written by :func:`write_trace`."""
    data = json.loads(Path(path).read_text())
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path} is not a latency trace (expected format {FORMAT!r})")
    return data


def trace_delay(path: str | Path, *, control_period_s: float | None = None, max_delay: int | None = None) -> TraceDelay:
    """A :class:`~rapac_rl.transforms.TraceDelay` replaying a recorded trace.

    Keyword Args:
        control_period_s: the simulated control period (default: the one it was measured at).
        max_delay: clip replayed delays to this many steps (the executor's ``max_delay``); in
            a real run such responses come too late and the executor starves instead.
    """
    data = read_trace(path)
    period = data["control_period_s"] if control_period_s is None else control_period_s
    latencies = data["round_trips_s"]
    if max_delay is not None:
        latencies = [min(x, max_delay * period) for x in latencies]
    return TraceDelay(latencies, control_period_s=period)
