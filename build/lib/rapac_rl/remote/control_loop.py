"""The robot side in wall-clock time: an env stepped at a fixed rate, its chunks from a policy server.

The env carries the usual :class:`~rapac_rl.transforms.DelayedActionChunk`, whose delay
model now gives the delay the client *expects* for each request (what the pending
actions and the policy are conditioned on). The executor keeps the queue, exposes the
pending actions, executes, pops and counts starvation exactly as in simulation; this loop
only decides, from the clock, when a response is installed (DESIGN.md's timeline with the
measured delay ``d`` in place of the simulated one):

- a request goes out at each request step without waiting (a background thread sends it);
  its measured delay is the number of control steps from the request to the first step
  that starts after the response arrived;
- a response measured at ``d`` steps with ``expected <= d <= max_delay`` is installed
  at step ``t + d`` before that step's action executes, aligned as the method requires
  (``"response"``: the chunk starts at ``t + expected``, so a response later than expected
  drops the ``d - expected`` actions whose time has passed; ``"request"``: the chunk
  starts at ``t``, its first ``d`` actions are dropped);
- an early response (``d < expected``) is held until step ``t + expected``;
- a response later than ``max_delay``, a request lost with the connection, or a server
  error installs nothing: the executor runs out its queue and then repeats its last
  action (counted in ``("executor", "starved_steps")``); the client reconnects on its own
  and the next request goes out on schedule.

The first request of an episode is served with delay 0: the loop waits for it (and for
the server, if it is down) before the episode's clock starts. Later requests expected at
delay 0 are synchronous: the loop waits for them, up to ``max_delay`` steps (then they are
handled as late ones).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from collections.abc import Iterator
from concurrent.futures import Future, wait

import torch
from tensordict import TensorDictBase
from torchrl.envs import Compose, EnvBase, TransformedEnv
from torchrl.envs.utils import step_mdp

from rapac_rl.progress import progress_bar
from rapac_rl.remote.actor import build_request
from rapac_rl.remote.client import PolicyClient, Reply, ServerError
from rapac_rl.rollouts import EpisodeRecord
from rapac_rl.transforms import DelayedActionChunk

OUTCOMES = ("installed", "late", "lost", "error", "unfinished")
"""What became of a request: its chunk was installed; it came back after ``max_delay`` (or not
before the next request); the connection was lost with it; the server answered with an error;
the episode ended before its response was due."""


@dataclasses.dataclass
class RequestRecord:
    """One request of a wall-clock episode."""

    step: int
    """The control step it was sent at (0 = the episode's first step)."""
    expected_delay: int
    """The delay the client conditioned it on (the executor's delay model)."""
    delay: int | None = None
    """Measured: control steps until the first step after its response arrived (None: no response)."""
    round_trip_s: float | None = None
    compute_s: float | None = None
    outcome: str = "lost"


@dataclasses.dataclass
class RemoteEpisodeRecord(EpisodeRecord):
    """An :class:`~rapac_rl.rollouts.EpisodeRecord` of a wall-clock episode; ``delays`` are the expected ones."""

    requests: list[RequestRecord] = dataclasses.field(default_factory=list)
    reconnects: int = 0
    """Connections the client re-established during the episode."""

    def count(self, outcome: str) -> int:
        return sum(r.outcome == outcome for r in self.requests)


def find_executor(env: EnvBase) -> DelayedActionChunk:
    """The :class:`~rapac_rl.transforms.DelayedActionChunk` among ``env``'s transforms."""
    transforms = [env.transform] if isinstance(env, TransformedEnv) else []
    while transforms:
        transform = transforms.pop()
        if isinstance(transform, DelayedActionChunk):
            return transform
        if isinstance(transform, Compose):
            transforms.extend(transform.transforms)
    raise ValueError(f"{type(env).__name__} has no DelayedActionChunk transform; append one to drive it remotely")


def install_chunk(executor: DelayedActionChunk, tensordict: TensorDictBase, chunk: torch.Tensor,
                  expected: int, delay: int) -> None:
    """Replaces the executor's queue in ``tensordict`` by a response measured at ``delay`` steps.

    The executor's own installation with ``delay == expected``, shifted by the lateness
    ``delay - expected``. At a request step the pending entries are rebuilt from the new queue.
    """
    rows = tensordict.shape
    aligned, mask = executor._align(chunk, torch.full((*rows, 1), expected, dtype=torch.int64))
    late = delay - expected
    aligned = torch.cat([aligned[..., late:, :], torch.zeros_like(aligned[..., :late, :])], -2)
    mask = torch.nn.functional.pad(mask[..., late:], (0, late))
    start = (expected if executor.alignment == "request" else 0) + late
    tensordict.set(executor.queue_keys["actions"], aligned)
    tensordict.set(executor.queue_keys["mask"], mask)
    tensordict.set(executor.state_keys["chunk_index"], torch.full((*rows, 1), start, dtype=torch.int64))
    if tensordict.get(executor.request_key).any():
        pending, pending_mask = executor._pending(aligned, mask, tensordict.get(executor.executed_action_key),
                                                  tensordict.get(executor.pending_keys["delay"]))
        tensordict.set(executor.pending_keys["actions"], pending)
        tensordict.set(executor.pending_keys["mask"], pending_mask)


def wait_until(deadline: float, spin_s: float = 0.0015) -> None:
    """Sleeps until ``perf_counter() >= deadline``; the last ``spin_s`` is spun for precision."""
    while (remaining := deadline - time.perf_counter()) > 0:
        time.sleep(remaining - spin_s if remaining > spin_s else 0)


@contextlib.contextmanager
def realtime_scheduling(priority: int | None) -> Iterator[None]:
    """Within the block the calling thread runs under ``SCHED_FIFO`` at ``priority`` (None: unchanged).

    What robot controllers do so that a busy machine does not delay the control tick;
    needs CAP_SYS_NICE (root, or an rtprio limit).
    """
    if priority is None:
        yield
        return
    before = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as err:
        raise PermissionError(f"cannot run the control loop under SCHED_FIFO priority {priority}: {err}") from None
    try:
        yield
    finally:
        os.sched_setscheduler(0, *before)


class RemoteControlLoop:
    """Steps ``env`` at ``control_hz`` in wall-clock time, its chunks requested from a policy server.

    All rows of a batched env share one request per request step (one batched message).
    Each call of :meth:`run_episode` resets the env and runs until every row finished its
    episode; a row's record covers its first episode.

    Args:
        env: a (batched) env whose transforms include a
            :class:`~rapac_rl.transforms.DelayedActionChunk` (its delay model gives the
            expected delays, its ``max_delay`` the latest usable response).
        client: a :class:`~rapac_rl.remote.PolicyClient`; the server's alignment and horizon
            must be the executor's.
        control_hz: control steps per second.

    Keyword Args:
        max_steps: stops an episode that has not ended after this many steps.
        first_request_timeout_s: how long the start of an episode waits for its first chunk.
        realtime_priority: if set, episodes run under ``SCHED_FIFO`` at this priority (1-99; see
            :func:`realtime_scheduling`), which keeps the tick on time on a loaded machine.

    Attributes:
        step_periods_s: the measured period of every control step so far.
        requests: every request so far (an episode's record holds copies of its own).

    Examples:
        >>> from rapac_rl.envs import make_env
        >>> from rapac_rl.policies import FlowActor, FlowMixerConfig, FlowPolicy
        >>> from rapac_rl.remote import PolicyClient, PolicyServer, actor_metadata
        >>> local = FlowActor(FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=1)))
        >>> server = PolicyServer(local, actor_metadata(local), port=0).start()
        >>> client = PolicyClient(server.url)
        >>> env = make_env("gym/Pendulum-v1", num_envs=2).append_transform(
        ...     DelayedActionChunk(8, 4, delay=2, alignment="request"))
        >>> records = RemoteControlLoop(env, client, control_hz=100, max_steps=20).run_episode()
        >>> [r.length for r in records], [q.step for q in records[0].requests]
        ([20, 20], [0, 4, 8, 12, 16])
        >>> client.close(); server.stop()
    """

    def __init__(self, env: EnvBase, client: PolicyClient, control_hz: float = 30.0, *,
                 max_steps: int = 100_000, first_request_timeout_s: float = 60.0,
                 realtime_priority: int | None = None):
        if not control_hz > 0:
            raise ValueError(f"control_hz must be > 0, got {control_hz!r}")
        self.env, self.client, self.period_s = env, client, 1.0 / control_hz
        self.executor = find_executor(env)
        self.metadata = client.metadata
        for name, ours in (("alignment", self.executor.alignment), ("horizon", self.executor.horizon)):
            if self.metadata[name] != ours:
                raise ValueError(f"the server's policy has {name}={self.metadata[name]!r} but the executor has "
                                 f"{name}={ours!r}")
        slots = self.metadata.get("max_delay")
        if slots is not None and self.executor.delay.max_value > slots:
            raise ValueError(f"the executor's delay model {self.executor.delay!r} can expect delays up to "
                             f"{self.executor.delay.max_value}, but the served policy takes at most {slots} pending actions")
        self.max_steps, self.first_request_timeout_s = max_steps, first_request_timeout_s
        self.realtime_priority = realtime_priority
        self.step_periods_s: list[float] = []
        self.requests: list[RequestRecord] = []
        self.overruns = 0
        """Steps that started later than one period after the previous one (the loop fell behind)."""
        self._slot_episodes = 0

    # ------------------------------------------------------------------ requests
    def _first_chunk(self, tensordict: TensorDictBase) -> Reply:
        deadline = time.monotonic() + self.first_request_timeout_s
        while True:
            try:
                return self.client.infer(build_request(tensordict, self.metadata), self.first_request_timeout_s)
            except ConnectionError as err:
                if time.monotonic() > deadline:
                    raise ConnectionError(f"no first chunk from {self.client.url} within "
                                          f"{self.first_request_timeout_s} s: {err}") from None
                self.client.wait_connected(max(deadline - time.monotonic(), 0.0))

    def _chunk(self, reply: Reply, tensordict: TensorDictBase) -> torch.Tensor:
        chunk = torch.from_numpy(reply.action_chunk)
        return chunk.reshape(*tensordict.shape, *chunk.shape[1:]).to(tensordict.device)

    @staticmethod
    def _settle(record: RequestRecord, future: Future) -> Reply | None:
        """Fills ``record`` from its finished ``future``; the reply, or None if there is none."""
        try:
            reply = future.result()
        except ServerError:
            record.outcome = "error"
            return None
        except ConnectionError:
            record.outcome = "lost"
            return None
        record.round_trip_s, record.compute_s = reply.round_trip_s, reply.compute_s
        return reply

    # ------------------------------------------------------------------ the loop
    def run_episode(self) -> list[RemoteEpisodeRecord]:
        """Resets the env and runs every row's episode in wall-clock time; one record per row."""
        with realtime_scheduling(self.realtime_priority):
            return self._run_episode()

    def _run_episode(self) -> list[RemoteEpisodeRecord]:
        executor, env = self.executor, self.env
        td = env.reset()
        rows = td.numel()
        reconnects_before = self.client.reconnects
        reply = self._first_chunk(td)
        requests = [RequestRecord(0, 0, 0, reply.round_trip_s, reply.compute_s, "installed")]
        install_chunk(executor, td, self._chunk(reply, td), 0, 0)
        inflight: tuple[RequestRecord, Future] | None = None
        abandoned: list[tuple[RequestRecord, Future]] = []
        held: tuple[RequestRecord, torch.Tensor] | None = None
        alive = torch.ones(rows, dtype=torch.bool)
        returns, lengths = torch.zeros(rows, dtype=torch.float64), torch.zeros(rows, dtype=torch.int64)
        success, starved = [None] * rows, [0] * rows
        start = time.perf_counter()
        last_start = None
        for step in range(self.max_steps):
            if step > 0:
                if inflight is not None and inflight[1].done():
                    record, future = inflight
                    inflight = None
                    reply = self._settle(record, future)
                    if reply is not None:
                        record.delay = step - record.step
                        if record.delay > executor.max_delay:
                            record.outcome = "late"
                        elif record.delay < record.expected_delay:
                            held = (record, self._chunk(reply, td))
                        else:
                            install_chunk(executor, td, self._chunk(reply, td), record.expected_delay, record.delay)
                            record.outcome = "installed"
                if held is not None and step - held[0].step == held[0].expected_delay:
                    install_chunk(executor, td, held[1], held[0].expected_delay, held[0].expected_delay)
                    held[0].outcome, held = "installed", None
                if bool(td.get(executor.request_key).any()):
                    if inflight is not None:
                        inflight[0].outcome = "late"
                        abandoned.append(inflight)
                    expected = int(td.get(executor.pending_keys["delay"]).max())
                    record = RequestRecord(step, expected)
                    requests.append(record)
                    future = self.client.submit(build_request(td, self.metadata))
                    inflight = (record, future)
                    if expected == 0:  # a synchronous request: the loop waits for it, up to d_max steps
                        wait([future], timeout=max(executor.max_delay, 1) * self.period_s)
                    if expected == 0 and future.done():
                        inflight, reply = None, self._settle(record, future)
                        if reply is not None:
                            record.delay, record.outcome = 0, "installed"
                            install_chunk(executor, td, self._chunk(reply, td), 0, 0)
            now = time.perf_counter()
            if last_start is not None:
                self.step_periods_s.append(now - last_start)
                self.overruns += now - last_start > 1.5 * self.period_s
            last_start = now
            td.set(executor.request_key, torch.zeros_like(td.get(executor.request_key)))
            td = env.step(td)
            nxt = td.get("next")
            done = nxt.get("done").reshape(rows)
            returns += torch.where(alive, nxt.get("reward").reshape(rows, -1).sum(-1).double(), 0.0)
            lengths += alive
            ended = alive & done
            for row in ended.nonzero().flatten().tolist():
                success[row] = bool(nxt.get("success").reshape(rows)[row]) if "success" in nxt.keys() else None
                starved[row] = int(nxt.get(executor.state_keys["starved_steps"]).reshape(rows)[row])
            alive &= ~done
            td = step_mdp(td)
            if not alive.any():
                break
            wait_until(start + (step + 1) * self.period_s)
        if held is not None:
            held[0].outcome = "unfinished"
        if inflight is not None:
            inflight[0].outcome = "unfinished"
        for record, future in [*abandoned, *([inflight] if inflight else [])]:
            if future.done():
                outcome = record.outcome
                self._settle(record, future)  # its round trip, for the trace
                record.outcome = outcome
        final_starved = td.get(executor.state_keys["starved_steps"]).reshape(rows)
        records = []
        for row in range(rows):
            mine = [r for r in requests if r.step < lengths[row]]
            records.append(RemoteEpisodeRecord(
                slot=row, index=self._slot_episodes, success=success[row], episode_return=float(returns[row]),
                length=int(lengths[row]), starved_steps=starved[row] if not alive[row] else int(final_starved[row]),
                delays=[r.expected_delay for r in mine], requests=[dataclasses.replace(r) for r in mine],
                reconnects=self.client.reconnects - reconnects_before,
            ))
        self._slot_episodes += 1
        self.requests += requests
        return records

    def run_episodes(self, episodes: int, *, progress: bool = True, description: str = "episodes"
                     ) -> list[RemoteEpisodeRecord]:
        """Runs :meth:`run_episode` until ``episodes`` records are in; the first ``episodes``, by (index, slot)."""
        records: list[RemoteEpisodeRecord] = []
        bar = progress_bar(episodes, description, disable=not progress, leave=False)
        try:
            while len(records) < episodes:
                batch = self.run_episode()
                records += batch
                bar.update(min(len(batch), episodes - bar.n))
        finally:
            bar.close()
        return records[:episodes]
