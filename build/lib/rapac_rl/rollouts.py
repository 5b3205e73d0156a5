"""Delayed-rollout collection: torchrl collectors reduced to one record per finished episode."""

from __future__ import annotations

import functools
import math
import pickle
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.envs import EnvBase

from rapac_rl.progress import progress_bar
from rapac_rl.results import standard_error


@dataclass
class EpisodeRecord:
    """What one finished episode under the delayed executor gave."""

    slot: int
    """Which env copy (row of the collected batch) ran it."""
    index: int
    """Its rank among the episodes of that slot (0 = the slot's first episode)."""
    success: bool | None
    """``("next", "success")`` at the last step, or None if the env has no success entry."""
    episode_return: float
    length: int
    starved_steps: int
    delays: list[int] = field(default_factory=list)
    """The delay of every request of the episode, in order (the first is 0), as told to the policy."""
    true_delays: list[int] | None = None
    """Where the executor estimates delays: the delay every request really took (``delays``
    then holds the estimates)."""

    def as_dict(self) -> dict:
        return asdict(self)


class EpisodeReducer:
    """Turns a stream of collector batches ``[*rows, T]`` into :class:`EpisodeRecord` s.

    Each row is one env copy; its partial episode carries over from one batch to the next.
    Only the first ``per_slot`` episodes of each row are kept, so that fast-ending
    episodes are not over-represented (collecting "the first N episodes to finish" would
    favour short, often failed or lucky, episodes).
    """

    def __init__(self, per_slot: int, success_key=("next", "success"), request_key="request",
                 delay_key=("pending", "delay"), starved_key=("next", "executor", "starved_steps"),
                 true_delay_key=("executor", "delay")):
        self.per_slot = per_slot
        self.success_key, self.request_key = success_key, request_key
        self.delay_key, self.starved_key, self.true_delay_key = delay_key, starved_key, true_delay_key
        self.records: list[EpisodeRecord] = []
        self._open: dict[int, dict] = {}
        self._finished: dict[int, int] = {}

    def full(self, num_slots: int) -> bool:
        return len(self._finished) == num_slots and all(n >= self.per_slot for n in self._finished.values())

    def add(self, batch: TensorDictBase) -> int:
        """Consumes a batch; returns how many kept episodes it finished."""
        batch = batch.reshape(-1, batch.shape[-1])
        done = batch["next", "done"].reshape(batch.shape).cpu()
        reward = batch["next", "reward"].reshape(*batch.shape, -1).sum(-1).double().cpu()
        request = batch[self.request_key].reshape(batch.shape).cpu()
        delay = batch[self.delay_key].reshape(batch.shape).cpu()
        starved = batch[self.starved_key].reshape(batch.shape).cpu()
        has_success = self.success_key in batch.keys(True)
        success = batch[self.success_key].reshape(batch.shape).cpu() if has_success else None
        has_true = self.true_delay_key in batch.keys(True)
        true_delay = batch[self.true_delay_key].reshape(batch.shape).cpu() if has_true else None
        kept = 0
        for row in range(batch.shape[0]):
            self._finished.setdefault(row, 0)
            start = 0
            ends = done[row].nonzero().flatten().tolist()
            for end in [*ends, None]:
                stop = batch.shape[1] if end is None else end + 1
                acc = self._open.setdefault(row, {"return": 0.0, "length": 0, "delays": [], "true_delays": []})
                acc["return"] += float(reward[row, start:stop].sum())
                acc["length"] += stop - start
                requested = request[row, start:stop]
                acc["delays"] += delay[row, start:stop][requested].tolist()
                if has_true:
                    acc["true_delays"] += true_delay[row, start:stop][requested].tolist()
                if end is not None:
                    del self._open[row]
                    if self._finished[row] < self.per_slot:
                        self.records.append(
                            EpisodeRecord(
                                slot=row,
                                index=self._finished[row],
                                success=bool(success[row, end]) if has_success else None,
                                episode_return=acc["return"],
                                length=acc["length"],
                                starved_steps=int(starved[row, end]),
                                delays=acc["delays"],
                                true_delays=acc["true_delays"] if has_true else None,
                            )
                        )
                        kept += 1
                    self._finished[row] += 1
                start = stop
        return kept


def collect_episodes(
    create_env_fn: Callable[[], EnvBase],
    policy: TensorDictModuleBase | Callable,
    episodes: int,
    *,
    num_workers: int = 1,
    steps_per_batch: int = 64,
    seed: int = 0,
    progress: bool = True,
    description: str = "episodes",
) -> list[EpisodeRecord]:
    """Runs ``policy`` on delayed envs with torchrl collectors until ``episodes`` have finished.

    Args:
        create_env_fn: builds one (possibly batched) env with a ``DelayedActionChunk``.
        policy: the actor; it sees the executor's entries and writes ``"action_chunk"``.
        episodes: number of episode records to return.

    Keyword Args:
        num_workers: 1 uses :class:`~torchrl.collectors.Collector` in this process; more uses
            :class:`~torchrl.collectors.MultiSyncCollector` over that many processes (then
            ``create_env_fn`` and ``policy`` must be picklable).
        steps_per_batch: control steps per env copy in one collected batch.
        seed: seeds the envs (and thus their initial states, the executor's delays and any action
            noise) before the first episode starts, so the same seed gives the same records.
        progress: show a progress bar.

    Returns:
        ``episodes`` records: the first episode of every env copy, then the second, and so on.
        A copy that has run its share of episodes is no longer stepped where the env honours
        torchrl's partial steps (:class:`~rapac_rl.transforms.EpisodeBudget`).

    Examples:
        >>> from rapac_rl.envs import make_env
        >>> from rapac_rl.policies.scripted import PendulumChunkPlanner
        >>> from torchrl.envs import TransformedEnv
        >>> from rapac_rl.transforms import DelayedActionChunk
        >>> make = lambda: TransformedEnv(make_env("gym/Pendulum-v1", num_envs=4),
        ...                               DelayedActionChunk(8, 4, delay=2))
        >>> records = collect_episodes(make, PendulumChunkPlanner(horizon=8), episodes=4, progress=False)
        >>> len(records), records[0].length, records[0].delays[:3]
        (4, 200, [0, 2, 2])
    """
    if num_workers > 1:
        _require_picklable(create_env_fn=create_env_fn, policy=policy)
    probe = create_env_fn()
    envs_per_worker = probe.batch_size.numel()
    probe.close(raise_if_closed=False)
    slots = envs_per_worker * num_workers
    frames = steps_per_batch * slots
    per_slot = math.ceil(episodes / slots)
    create_env_fn = functools.partial(_budgeted_env, create_env_fn, per_slot)
    if num_workers == 1:
        collector = Collector(
            create_env_fn, policy, frames_per_batch=frames, total_frames=-1,
            auto_register_policy_transforms=False,
        )
    else:
        collector = MultiSyncCollector(
            [create_env_fn] * num_workers, policy_factory=[functools.partial(worker_policy, policy, worker)
                                                           for worker in range(num_workers)],
            frames_per_batch=frames, total_frames=-1, auto_register_policy_transforms=False,
        )
    collector.set_seed(seed)
    collector.reset()  # the collector reset its envs before they were seeded: start every episode seeded
    reducer = EpisodeReducer(per_slot=per_slot)
    bar = progress_bar(reducer.per_slot * slots, description, disable=not progress, leave=False)
    try:
        for batch in collector:
            bar.update(reducer.add(batch))
            if reducer.full(slots):
                break
    finally:
        bar.close()
        collector.shutdown()
    records = sorted(reducer.records, key=lambda r: (r.index, r.slot))
    return records[:episodes]


def _budgeted_env(create_env_fn: Callable[[], EnvBase], episodes: int) -> EnvBase:
    """The env of ``create_env_fn`` with an :class:`~rapac_rl.transforms.EpisodeBudget` of ``episodes`` per copy."""
    from rapac_rl.transforms import EpisodeBudget

    return create_env_fn().append_transform(EpisodeBudget(episodes))


def worker_policy(policy: TensorDictModuleBase | Callable, worker: int) -> TensorDictModuleBase | Callable:
    """``policy`` as collector worker ``worker`` runs it: each ``torch.Generator`` it holds (the
    actors' noise) is reseeded to a stream of that worker's own, so that the workers' copies do
    not draw the same noise; worker 0 keeps the stream it was given.

    Examples:
        >>> import torch
        >>> from rapac_rl.policies import FlowMixerConfig, FlowPolicy
        >>> from rapac_rl.policies.generator_actor import GeneratorActor
        >>> actor = GeneratorActor(FlowPolicy(FlowMixerConfig(obs_dim=3, action_dim=2)),
        ...                        generator=torch.Generator().manual_seed(5))
        >>> [worker_policy(actor, w).generator.initial_seed() for w in (0, 1)]
        [5, 1000008]
    """
    if worker:
        modules = policy.modules() if isinstance(policy, torch.nn.Module) else ()
        generators = {id(g): g for g in (getattr(m, "generator", None) for m in modules)
                      if isinstance(g, torch.Generator)}
        for generator in generators.values():
            generator.manual_seed(generator.initial_seed() + WORKER_SEED_STRIDE * worker)
    return policy


WORKER_SEED_STRIDE = 1_000_003


def _require_picklable(**objects) -> None:
    """Worker processes get these by pickling; a failure there would hang the collector."""
    for name, obj in objects.items():
        try:
            pickle.dumps(obj)
        except Exception as err:
            raise ValueError(
                f"{name}={obj!r} cannot be pickled ({err}); with num_workers > 1 it must be "
                "picklable (a module-level function or class, no lambdas or local functions)"
            ) from None


def success_rate(records: list[EpisodeRecord]) -> tuple[float, float]:
    """Mean success and its standard error over ``records``."""
    if not records:
        raise ValueError("no episodes to average")
    if any(r.success is None for r in records):
        raise ValueError("these episodes have no success entry: the env writes no ('next', 'success')")
    rate = sum(bool(r.success) for r in records) / len(records)
    return rate, standard_error(rate, len(records))


def estimation_error(records: list[EpisodeRecord]) -> dict:
    """Estimate minus true delay over the requests of ``records`` (told delays in ``delays``,
    ``true_delays`` set) but each episode's first: mean, mean absolute, and the fractions of
    late (estimate below the true delay) and early responses."""
    errors = [e - d for r in records for e, d in zip(r.delays[1:], r.true_delays[1:])]
    n = max(len(errors), 1)
    return {
        "requests": len(errors),
        "true_delay_mean": sum(d for r in records for d in r.true_delays[1:]) / n,
        "estimate_error_mean": sum(errors) / n,
        "estimate_abs_error_mean": sum(abs(e) for e in errors) / n,
        "late_fraction": sum(e < 0 for e in errors) / n,
        "early_fraction": sum(e > 0 for e in errors) / n,
    }
