"""The robot-side executor: action chunks that come back ``d`` control steps late."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Bounded, Categorical, Composite, Unbounded

from rapac_rl.transforms.delay_estimators import DelayEstimator
from rapac_rl.transforms.delay_models import DelayModel, FixedDelay, as_delay_model
from rapac_rl.transforms.seeding import SeededTransform, derive_seed

ALIGNMENTS = ("response", "request")


def _key(root: NestedKey, leaf: str) -> tuple[str, ...]:
    return (*((root,) if isinstance(root, str) else root), leaf)


class DelayedActionChunk(SeededTransform):
    """Executes action chunks that arrive ``d`` control steps after they were requested.

    Every ``execute`` (K) steps the executor sets ``"request"``; the policy answers in the
    same step with an ``"action_chunk"`` of ``horizon`` (H) actions, computed from the
    observation at that step and the pending actions the executor exposes. The chunk
    becomes usable ``d`` steps later (``d`` from the delay model; the first request after
    a reset has ``d = 0``). Meanwhile the executor keeps executing its queue, so the
    ``d`` pending actions are known at the request. When the response arrives it
    replaces the queue:

    - ``alignment="response"`` (RAPAC): the chunk starts at the arrival step, queue = chunk[0:H];
    - ``alignment="request"`` (Naive, RTC): the chunk starts at the request step, queue = chunk[d:H].

    Every step executes the queue head; an empty queue repeats the last executed action
    and counts a starved step. The base env's action is driven by the executor: the
    transformed env's action is ``"action_chunk"``.

    With an ``estimator`` (:mod:`~rapac_rl.transforms.delay_estimators`) the executor does
    not tell the policy the true delay ``d`` of a request but its estimate ``d_hat``, made
    before the response arrives: the pending actions and ``("pending", "delay")`` are built
    for ``d_hat``, and the pending actions always execute, as announced. The response is
    installed at ``t + max(d, d_hat)`` and aligned to the actual time:

    - early (``d < d_hat``): it is held until ``t + d_hat``, its estimated step, and
      installed as if the delay had been ``d_hat``;
    - late (``d > d_hat``): the steps ``t + d_hat .. t + d - 1`` go on with the queue
      beyond the pending actions (its last action repeated, counted as starved, where it
      runs out); at ``t + d`` the chunk's entries for the elapsed steps are dropped:
      queue = chunk[d - d_hat:H] with ``"response"`` alignment (chunk[0] was planned
      for ``t + d_hat``), chunk[d:H] with ``"request"`` alignment (chunk[0] was planned for ``t``).

    ``d_hat == d`` is the executor without an estimator. A request's true delay is
    measured by the next request of its episode and fed to the estimator; a reset starts
    with no measurements (the estimator's ``initial`` estimate) and the first request
    after it, served at delay 0, is not measured.

    Keys written (all declared in the observation and state specs; the executor keeps no
    state on itself, so batched envs, ``ParallelEnv`` and collectors work unchanged):

    - ``"request"`` bool ``[*B, 1]``: the policy must return a chunk at this step.
    - ``("pending", "actions" | "mask" | "delay")``: ``[*B, max_delay, A]``, ``[*B, max_delay]``,
      ``[*B, 1]``: the actions that will execute while the request is in flight, zero-padded,
      with their validity mask and the delay. Set at request steps and held until the next.
    - ``("queue", "actions" | "mask")``: ``[*B, H, A]``, ``[*B, H]``: every action still planned
      from this step on. At a request its valid head is the pending actions; where the
      queue holds fewer than ``d``, the pending entries go on with its last action repeated.
    - ``("next", "executed_action")`` ``[*B, A]``: the action the base env executed.
    - ``("executor", ...)``: the in-flight chunk, its countdown, the step count since the
      reset, the index within its chunk of the queue head, and the starved steps of the episode;
      with an estimator also ``"delay"`` (the true delay of the latest request) and the
      latest measured delays (``"measured_delays"``, oldest first, ``"measured_count"`` of them valid).

    Per-step correctors (A2C2) compose without forking the executor: in
    ``Compose(corrector, DelayedActionChunk(...))`` the corrector's ``inv`` runs after the
    executor's, sees the base ``"action"`` it chose and ``"executed_index"`` (that action's
    index within its chunk; both exist only on the way to the base env), and may change
    ``"action"``; ``executed_action`` records what finally ran.

    Args:
        horizon: chunk length H returned by the policy.
        execute: K, steps between requests; ``1 <= K <= H``.
        delay: an int (fixed delay) or a :class:`~rapac_rl.transforms.DelayModel`.
        max_delay: pending slots ``d_max``; ``delay <= max_delay <= K``. Defaults to K, so
            the pending entries have the same shape whatever the delay.
        alignment: ``"response"`` or ``"request"``.
        estimator: a :class:`~rapac_rl.transforms.DelayEstimator`; the policy is told its
            estimate instead of the true delay. Defaults to None: the policy is told the true delay.

    Keyword Args:
        action_key: the base env's action key. Defaults to the base env's (``"action"``).
        chunk_key, request_key, pending_key, queue_key, executed_action_key, state_key,
        executed_index_key: where the executor reads the chunk and writes its entries.

    Examples:
        >>> import torch
        >>> from torchrl.envs import GymEnv, TransformedEnv
        >>> from rapac_rl.transforms import DelayedActionChunk
        >>> env = TransformedEnv(GymEnv("Pendulum-v1"), DelayedActionChunk(horizon=8, execute=4, delay=2))
        >>> _ = env.set_seed(0)
        >>> def policy(td):  # a chunk of constant torques, only when requested
        ...     return td.set("action_chunk", torch.full((8, 1), 0.5) * td["request"].unsqueeze(-1))
        >>> rollout = env.rollout(12, policy)
        >>> rollout["request"].squeeze(-1).tolist()
        [True, False, False, False, True, False, False, False, True, False, False, False]
        >>> rollout["pending", "delay"].squeeze(-1).tolist()
        [0, 0, 0, 0, 2, 2, 2, 2, 2, 2, 2, 2]
        >>> rollout["next", "executed_action"].shape
        torch.Size([12, 1])
    """

    seed_salt = 0x5EED_DAC

    def __init__(
        self,
        horizon: int,
        execute: int,
        delay: int | DelayModel,
        max_delay: int | None = None,
        alignment: str = "response",
        estimator: DelayEstimator | None = None,
        *,
        action_key: NestedKey | None = None,
        chunk_key: NestedKey = "action_chunk",
        request_key: NestedKey = "request",
        pending_key: NestedKey = "pending",
        queue_key: NestedKey = "queue",
        executed_action_key: NestedKey = "executed_action",
        state_key: NestedKey = "executor",
        executed_index_key: NestedKey = "executed_index",
    ):
        super().__init__()
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got horizon={horizon!r}")
        if int(execute) != execute or not 1 <= execute <= horizon:
            raise ValueError(
                f"execute must be an integer in [1, horizon={horizon}], got execute={execute!r}"
            )
        self.horizon, self.execute = int(horizon), int(execute)
        self.delay = as_delay_model(delay)
        max_delay = self.execute if max_delay is None else max_delay
        if int(max_delay) != max_delay or not 0 <= max_delay <= self.execute:
            raise ValueError(
                f"max_delay must be an integer in [0, execute={self.execute}], got max_delay={max_delay!r}"
            )
        self.max_delay = int(max_delay)
        if self.delay.max_value > self.max_delay:
            raise ValueError(
                f"delay model {self.delay!r} can produce delays up to {self.delay.max_value}, "
                f"over max_delay={self.max_delay}"
            )
        if alignment not in ALIGNMENTS:
            raise ValueError(f"alignment must be one of {ALIGNMENTS}, got alignment={alignment!r}")
        self.alignment = alignment
        if estimator is not None and not isinstance(estimator, DelayEstimator):
            raise TypeError(f"estimator must be a DelayEstimator or None, got estimator={estimator!r}")
        self.estimator = estimator
        if estimator is not None:
            # estimate noise has its own stream, so the true delays do not depend on the estimator
            self.estimate_generator = torch.Generator()
            self.estimate_generator.manual_seed(int(torch.randint(0, 2**62, ())))
        self._action_key = action_key
        self.chunk_key = chunk_key
        self.request_key = request_key
        self.pending_key, self.queue_key, self.state_key = pending_key, queue_key, state_key
        self.pending_keys = {k: _key(pending_key, k) for k in ("actions", "mask", "delay")}
        self.queue_keys = {k: _key(queue_key, k) for k in ("actions", "mask")}
        self.executed_action_key = executed_action_key
        self.state_keys = {
            k: _key(state_key, k)
            for k in ("inflight", "arrival_in", "step", "chunk_index", "starved_steps", "delay",
                      "measured_delays", "measured_count")
        }
        self.executed_index_key = executed_index_key
        # Known at construction, these let the hot path skip work that cannot change anything:
        # with a delay that is always 0 and no estimator nothing is ever pending or in flight,
        # and with the true delay told to the policy a response-aligned chunk is never shifted.
        self._synchronous = self.delay.max_value == 0 and estimator is None
        self._offset_is_zero = estimator is None and (alignment == "response" or self.delay.max_value == 0)
        self._fresh_cache: dict[tuple, dict[NestedKey, torch.Tensor]] = {}
        self._constants: dict[tuple, torch.Tensor] = {}

    def seed(self, seed: int) -> None:
        super().seed(seed)
        if self.estimator is not None:
            self.estimate_generator.manual_seed(derive_seed(seed, self.seed_salt + 1))

    @property
    def action_key(self) -> NestedKey:
        """The base env's action key (resolved from the parent env on first use)."""
        if self._action_key is None:
            self._action_key = self.parent.action_key if self.parent is not None else "action"
        return self._action_key

    # ---------------------------------------------------------------- specs
    def _entry_specs(self, action_spec, shape: torch.Size, device) -> dict[NestedKey, object]:
        H, D = self.horizon, self.max_delay
        A = action_spec.shape[len(shape):]
        dtype = action_spec.dtype

        def count(high: int) -> Bounded:
            return Bounded(0, high, shape=(*shape, 1), dtype=torch.int64, device=device)

        def flags(n: int) -> Categorical:
            return Categorical(2, shape=(*shape, n), dtype=torch.bool, device=device)

        def actions(*n: int) -> Unbounded:
            return Unbounded(shape=(*shape, *n, *A), dtype=dtype, device=device)

        big = torch.iinfo(torch.int64).max
        specs = {
            self.request_key: flags(1),
            self.pending_keys["actions"]: actions(D),
            self.pending_keys["mask"]: flags(D),
            self.pending_keys["delay"]: count(D),
            self.queue_keys["actions"]: actions(H),
            self.queue_keys["mask"]: flags(H),
            self.executed_action_key: actions(),
            self.state_keys["inflight"]: actions(H),
            self.state_keys["arrival_in"]: count(D),
            self.state_keys["step"]: count(big),
            self.state_keys["chunk_index"]: count(big),
            self.state_keys["starved_steps"]: count(big),
        }
        if self.estimator is not None:
            specs[self.state_keys["delay"]] = count(D)
            if self.estimator.window:
                window = self.estimator.window
                specs[self.state_keys["measured_delays"]] = Bounded(
                    0, D, shape=(*shape, window), dtype=torch.int64, device=device)
                specs[self.state_keys["measured_count"]] = count(window)
        return specs

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        shape, device = input_spec.shape, input_spec.device
        action_spec = input_spec["full_action_spec"][self.action_key]
        chunk_spec = action_spec.clone().unsqueeze(len(shape)).expand(
            *shape, self.horizon, *action_spec.shape[len(shape):]
        )
        del input_spec["full_action_spec"][self.action_key]
        input_spec["full_action_spec"][self.chunk_key] = chunk_spec
        if input_spec.get("full_state_spec", None) is None:
            input_spec["full_state_spec"] = Composite(shape=shape, device=device)
        for key, spec in self._entry_specs(action_spec, shape, device).items():
            input_spec["full_state_spec"][key] = spec
        return input_spec

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        action_spec = self.parent.full_action_spec[self.action_key]
        shape = observation_spec.shape
        for key, spec in self._entry_specs(action_spec, shape, observation_spec.device).items():
            observation_spec[key] = spec
        return observation_spec

    # ---------------------------------------------------------------- reset
    def _fresh_state(self, tensordict_reset: TensorDictBase) -> dict[NestedKey, torch.Tensor]:
        """The entries of a reset row, built once per batch shape and device (callers must not modify them)."""
        cache_key = (tuple(tensordict_reset.shape), tensordict_reset.device)
        state = self._fresh_cache.get(cache_key)
        if state is None:
            action_spec = self.parent.full_action_spec[self.action_key]
            specs = self._entry_specs(action_spec, tensordict_reset.shape, tensordict_reset.device)
            state = {key: spec.zero() for key, spec in specs.items()}
            state[self.request_key] = ~state[self.request_key]
            self._fresh_cache[cache_key] = state
        return state

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        state = self._fresh_state(tensordict_reset)
        reset = tensordict.get(self.parent.reset_keys[0], None) if tensordict is not None else None
        if reset is not None and not reset.all() and tensordict.get(self.request_key, None) is not None:
            reset = reset.reshape(tensordict_reset.shape)
            for key, fresh in state.items():
                mask = reset.reshape(*reset.shape, *(1,) * (fresh.ndim - reset.ndim))
                tensordict_reset.set(key, torch.where(mask, fresh, tensordict.get(key)))
        else:
            for key, fresh in state.items():
                tensordict_reset.set(key, fresh.clone())
        return tensordict_reset

    def _reset_on_native_autoreset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._reset(tensordict, tensordict_reset)

    # ---------------------------------------------------------------- responses
    def receive(self, tensordict: TensorDictBase, chunk: torch.Tensor, delay: torch.Tensor | int,
                rows: torch.Tensor | None = None) -> TensorDictBase:
        """Hands the executor the response to the latest request, ``delay`` control steps after that request.

        For responses that arrive on their own time (from a policy server, see
        :class:`~rapac_rl.remote.RemoteControlLoop`): call it at the step where the response is
        there, before that step's ``env.step``, with ``delay`` the steps since the request (the
        request was at ``t``, this is step ``t + delay``), and clear ``"request"`` before every
        ``env.step`` so that the executor does not look for the chunk itself. The response is
        then installed exactly as the executor installs its own, with ``delay`` as the request's
        true delay and ``("pending", "delay")`` as its announced one ``d_hat``: an early one
        (``delay < d_hat``) is held and installed at step ``t + d_hat``; any other is installed
        now, with the chunk's entries for the elapsed steps dropped as the alignment requires.
        At a request step the pending entries are rebuilt from the new queue. With an
        estimator, ``delay`` becomes the request's measured delay (``("executor", "delay")``),
        which the estimator reads at the next request.

        Args:
            tensordict: the root tensordict of the current step (``env.reset()``'s output or
                the step's ``step_mdp``), updated in place and returned.
            chunk: ``[*B, H, A]``, the response.
            delay: ``[*B, 1]`` int64 (or an int for every row), at most ``max_delay``.
            rows: bool ``[*B, 1]``, the rows the response is for (all by default).

        Examples:
            >>> import torch
            >>> from torchrl.envs import GymEnv, TransformedEnv
            >>> executor = DelayedActionChunk(8, 4, delay=2, alignment="request")
            >>> env = TransformedEnv(GymEnv("Pendulum-v1"), executor)
            >>> td = executor.receive(env.reset(), torch.zeros(8, 1), 0)  # the episode's first chunk
            >>> td["queue", "mask"].sum().item()
            8
        """
        queue_td, state_td, pending_td = (tensordict.get(k) for k in (self.queue_key, self.state_key, self.pending_key))
        announced = pending_td.get("delay")
        delay = torch.as_tensor(delay, dtype=torch.int64, device=announced.device).expand_as(announced)
        if ((delay < 0) | (delay > self.max_delay)).any():
            raise ValueError(f"delay must lie in [0, max_delay={self.max_delay}], got {delay.flatten().tolist()}")
        rows = torch.ones_like(tensordict.get(self.request_key)) if rows is None else rows
        queue, queue_mask = queue_td.get("actions"), queue_td.get("mask")
        chunk = self._check_chunk(chunk.to(queue.device), rows, queue)
        if self.estimator is not None:
            state_td.set("delay", torch.where(rows, delay, state_td.get("delay")))
        queue, queue_mask, chunk_index = self._schedule(
            state_td, chunk, rows, delay, announced, queue, queue_mask, state_td.get("chunk_index"), elapsed=delay)
        queue_td.set("actions", queue)
        queue_td.set("mask", queue_mask)
        state_td.set("chunk_index", chunk_index)
        request = tensordict.get(self.request_key)
        if request.any():
            self._expose_pending(pending_td, queue, queue_mask, tensordict.get(self.executed_action_key), request,
                                 announced)
        return tensordict

    def _schedule(self, state_td: TensorDictBase, chunk: torch.Tensor, rows: torch.Tensor, true_delay: torch.Tensor,
                  announced: torch.Tensor, queue: torch.Tensor, queue_mask: torch.Tensor, chunk_index: torch.Tensor,
                  elapsed: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Installs the response of ``rows`` now, or puts it in flight until its step.

        A response to a request at ``t`` with true delay ``d`` and announced delay ``d_hat``
        is installed at ``t + max(d, d_hat)``, aligned by :meth:`_offset`. ``elapsed`` is the
        steps since the request (None: this is the request's step). Returns the queue, its
        mask and the queue head's chunk index after the rows installed now; the rows whose
        response is still due go in flight (``state_td``'s ``"inflight"`` and ``"arrival_in"``).
        """
        at_request = elapsed is None
        offset = None if self._offset_is_zero and at_request else self._offset(true_delay, announced)
        aligned, aligned_mask = self._align(chunk, offset)
        if at_request:
            install_in = true_delay if self.estimator is None else torch.maximum(true_delay, announced)
        else:
            install_in = torch.maximum(true_delay, announced) - elapsed
        now = rows if self._synchronous else rows & (install_in == 0)
        queue = torch.where(now.unsqueeze(-1), aligned, queue)
        queue_mask = torch.where(now, aligned_mask, queue_mask)
        chunk_index = torch.where(now, 0 if offset is None else offset, chunk_index)
        if not self._synchronous:
            later = rows & (install_in > 0)
            if later.any():
                state_td.set("inflight", torch.where(later.unsqueeze(-1), aligned, state_td.get("inflight")))
                state_td.set("arrival_in", torch.where(later, install_in, state_td.get("arrival_in")))
        return queue, queue_mask, chunk_index

    def _offset(self, true_delay: torch.Tensor, estimate: torch.Tensor) -> torch.Tensor:
        """The index in the chunk of the action that runs when the response is installed.

        The response is installed at ``t + max(d, d_hat)``; chunk[0] was planned for
        ``t + d_hat`` (response alignment) or for ``t`` (request alignment).
        """
        if self.alignment == "response":
            return (true_delay - estimate).clamp(min=0)
        return torch.maximum(true_delay, estimate)

    def _align(self, chunk: torch.Tensor, offset: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """The queue a response installs (chunk[offset:H], then its last action), and its mask; None is offset 0."""
        if offset is None:
            return chunk, self._constant("all_valid", chunk.shape[:-1], chunk.device)
        steps = self._constant("steps", (self.horizon,), chunk.device)
        index = (steps + offset).clamp(max=self.horizon - 1)
        return chunk.gather(-2, index.unsqueeze(-1).expand_as(chunk)), self._inflight_mask(offset)

    def _inflight_mask(self, offset: torch.Tensor) -> torch.Tensor:
        return self._constant("steps", (self.horizon,), offset.device) < self.horizon - offset

    def _constant(self, name: str, shape: tuple[int, ...], device) -> torch.Tensor:
        """A cached constant: ``"steps"`` (arange(shape[-1])), ``"slots"`` (arange over pending
        slots), ``"all_valid"`` (True everywhere)."""
        key = (name, tuple(shape), device)
        value = self._constants.get(key)
        if value is None:
            if name == "all_valid":
                value = torch.ones(shape, dtype=torch.bool, device=device)
            else:
                value = torch.arange(shape[-1], device=device)
            self._constants[key] = value
        return value

    # ---------------------------------------------------------------- step
    def _check_chunk(self, chunk: torch.Tensor, request: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        expected = (*ref.shape[:-2], self.horizon, ref.shape[-1])
        if tuple(chunk.shape) != expected:
            raise ValueError(
                f"{self.chunk_key!r} has shape {tuple(chunk.shape)}, expected {expected} "
                f"(batch, horizon={self.horizon}, action dim={ref.shape[-1]})"
            )
        if not chunk.sum().isfinite():  # one reduction; a NaN or inf anywhere makes the sum non-finite
            bad = ~torch.isfinite(chunk).flatten(-2).all(-1) & request.squeeze(-1)
            if bad.any():
                where = "" if bad.ndim == 0 else f" at env indices {_indices(bad)}"
                raise ValueError(f"{self.chunk_key!r} has non-finite values (NaN or inf){where}")
        return chunk

    def _read_chunk(self, tensordict: TensorDictBase, request: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        chunk = tensordict.get(self.chunk_key, None)
        if chunk is None:
            rows = request.squeeze(-1).nonzero().flatten().tolist()
            raise KeyError(
                f"{self.chunk_key!r} is missing at a request step (request is true for env "
                f"indices {rows}); the policy must write it where {self.request_key!r} is true"
            )
        return self._check_chunk(chunk, request, ref)

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        # The hot path of every control step: leaves are read and written through their
        # sub-tensordicts (string keys), which costs far less than nested-key access.
        pending_td = tensordict.get(self.pending_key)
        queue_td = tensordict.get(self.queue_key)
        state_td = tensordict.get(self.state_key)
        request = tensordict.get(self.request_key)
        announced = pending_td.get("delay")
        true_delay = announced if self.estimator is None else state_td.get("delay")
        queue, queue_mask = queue_td.get("actions"), queue_td.get("mask")
        chunk_index = state_td.get("chunk_index")
        if request.any():
            chunk = self._read_chunk(tensordict, request, queue)
            queue, queue_mask, chunk_index = self._schedule(state_td, chunk, request, true_delay, announced,
                                                            queue, queue_mask, chunk_index)

        # execute the head (or repeat the last action) and pop it
        has_action = queue_mask[..., :1]
        action = torch.where(has_action, queue[..., 0, :], tensordict.get(self.executed_action_key))
        tensordict.set(self.action_key, action)
        tensordict.set(self.executed_index_key, chunk_index)
        queue = torch.nn.functional.pad(queue[..., 1:, :], (0, 0, 0, 1))
        queue_mask = torch.nn.functional.pad(queue_mask[..., 1:], (0, 1))
        chunk_index = chunk_index + has_action
        state_td.set("starved_steps", state_td.get("starved_steps") + ~has_action)

        # a response due at the next step replaces the queue before that step executes
        if not self._synchronous:
            arrival_in = state_td.get("arrival_in")
            if arrival_in.any():
                arrives = arrival_in == 1
                if arrives.any():
                    offset = self._offset(true_delay, announced)
                    queue = torch.where(arrives.unsqueeze(-1), state_td.get("inflight"), queue)
                    queue_mask = torch.where(arrives, self._inflight_mask(offset), queue_mask)
                    chunk_index = torch.where(arrives, offset, chunk_index)
                state_td.set("arrival_in", (arrival_in - 1).clamp(min=0))

        # schedule the next request and expose its pending actions
        step = state_td.get("step") + 1
        next_request = (step % self.execute) == 0
        if not self._synchronous and next_request.any():
            if type(self.delay) is FixedDelay and self.estimator is None:  # no draw: the same delay for all
                delay = announced.masked_fill(next_request, self.delay.d)
            else:
                sampled = torch.where(next_request, self._sample_delay(next_request), true_delay)
                if self.estimator is None:
                    delay = sampled
                else:
                    delay = self._estimate(state_td, next_request, step, true_delay, sampled, announced)
            self._expose_pending(pending_td, queue, queue_mask, action, next_request, delay)

        tensordict.set(self.request_key, next_request)
        queue_td.set("actions", queue)
        queue_td.set("mask", queue_mask)
        state_td.set("step", step)
        state_td.set("chunk_index", chunk_index)
        return tensordict

    def _estimate(self, state_td, requests, step, previous, true_delay, estimate):
        """Records the previous request's measured delay, then estimates the next ones."""
        window = self.estimator.window
        measured = count = None
        if window:
            measured, count = state_td.get("measured_delays"), state_td.get("measured_count")
            # the request at step - K was measured, unless it was the reset's (served at delay 0)
            record = requests & (step > self.execute)
            measured = torch.where(record, torch.cat([measured[..., 1:], previous], -1), measured)
            count = torch.where(record, (count + 1).clamp(max=window), count)
            state_td.set("measured_delays", measured)
            state_td.set("measured_count", count)
        guess = self.estimator.estimate(measured, count, true_delay, requests, self.max_delay,
                                        self.estimate_generator)
        state_td.set("delay", true_delay)
        return torch.where(requests, guess, estimate)

    def _sample_delay(self, requests: torch.Tensor) -> torch.Tensor:
        delay = torch.zeros_like(requests, dtype=torch.int64)
        n = int(requests.sum())
        sampled = self.delay.sample(n, self.generator).to(delay.device)
        if sampled.numel() and (sampled.max() > self.max_delay or sampled.min() < 0):
            bad = sampled[(sampled > self.max_delay) | (sampled < 0)][0].item()
            raise ValueError(
                f"delay model {self.delay!r} sampled a delay of {bad} steps, outside [0, max_delay={self.max_delay}]"
            )
        return delay.masked_scatter(requests, sampled)

    def _expose_pending(self, pending_td, queue, queue_mask, action, rows, delay) -> None:
        """Sets the pending entries of ``rows`` for a request of ``delay`` steps from this queue."""
        pending, pending_mask = self._pending(queue, queue_mask, action, delay)
        pending_td.set("actions", torch.where(rows.unsqueeze(-1), pending, pending_td.get("actions")))
        pending_td.set("mask", torch.where(rows, pending_mask, pending_td.get("mask")))
        pending_td.set("delay", delay)

    def _pending(self, queue, queue_mask, action, delay):
        """The first ``d`` actions to execute: the queue head, then its last action repeated."""
        slots = self._constant("slots", (self.max_delay,), queue.device)
        length = queue_mask.sum(-1, keepdim=True)
        index = torch.minimum(slots, length - 1).clamp(min=0)
        head = queue.gather(-2, index.unsqueeze(-1).expand(*index.shape, queue.shape[-1]))
        head = torch.where((length > 0).unsqueeze(-1), head, action.unsqueeze(-2))
        mask = slots < delay
        return torch.where(mask.unsqueeze(-1), head, 0.0), mask

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        for key in (self.request_key, self.pending_key, self.queue_key, self.state_key):
            next_tensordict.set(key, tensordict.get(key))
        next_tensordict.set(self.executed_action_key, tensordict.get(self.action_key))
        return next_tensordict

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(horizon={self.horizon}, execute={self.execute}, delay={self.delay!r}, "
            f"max_delay={self.max_delay}, alignment={self.alignment!r}"
            + (f", estimator={self.estimator!r})" if self.estimator is not None else ")")
        )


def _indices(mask: torch.Tensor) -> list:
    """The batch indices where ``mask`` is true: ``[1, 3]`` for one batch dimension, tuples for more."""
    rows = mask.nonzero().tolist()
    return [r[0] for r in rows] if mask.ndim == 1 else [tuple(r) for r in rows]
