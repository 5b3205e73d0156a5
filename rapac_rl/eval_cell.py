"""One cell of an evaluation grid (task, method, delay, seed): its settings and the run that gives its record.

``python -m rapac_rl.eval`` and ``python -m rapac_rl.estimation_eval`` run their cells with
:func:`run_cells`: :func:`run_cell` one cell after the other in this process, or as Ray
tasks (:mod:`rapac_rl.ray_backend`). A cell is a plain picklable value, so its record
does not depend on where it ran.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from rapac_rl.transforms import DelayEstimator, DelayModel


@dataclass(frozen=True)
class EvalCell:
    """Everything one cell's rollouts need.

    ``delay`` is a fixed delay in control steps or a delay model (the true delay of every
    request); with an ``estimator`` the policy is told its estimate instead.
    """

    task: str
    method: str
    delay: int | DelayModel
    seed: int
    noise_scale: float
    horizon: int
    execute: int
    episodes: int
    action_noise: float
    checkpoints: Path
    num_envs: int = 25
    workers: int = 1
    threads: int = 1
    estimator: DelayEstimator | None = None

    @property
    def label(self) -> str:
        estimate = f" estimate={self.estimator!r}" if self.estimator is not None else ""
        return f"{self.task} {self.method} d={self.delay}{estimate} seed={self.seed}"


def run_cell(cell: EvalCell, progress: bool = True) -> dict:
    """Runs the cell's episodes; returns its record for :class:`~rapac_rl.results.ResultStore`.

    With an estimator the record also holds the estimation error over all requests but
    the first of each episode (estimate minus true delay: mean, mean absolute, and the
    fractions of late and early responses).
    """
    import torch
    from torchrl.envs import Compose

    from rapac_rl.envs import make_env
    from rapac_rl.methods import MethodContext, methods_for
    from rapac_rl.rollouts import collect_episodes, success_rate
    from rapac_rl.transforms import DelayedActionChunk

    torch.set_num_threads(cell.threads)
    method = methods_for(cell.task)[cell.method]
    built = method.build(MethodContext(cell.task, cell.seed, cell.horizon, cell.execute, cell.checkpoints,
                                       cell.noise_scale))

    def create_env():
        env = make_env(cell.task, num_envs=cell.num_envs, action_noise=cell.action_noise)
        executor = DelayedActionChunk(cell.horizon, cell.execute, cell.delay, alignment=built.alignment,
                                      estimator=cell.estimator)
        return env.append_transform(Compose(built.corrector(), executor) if built.corrector else executor)

    start = time.time()
    records = collect_episodes(create_env, built.actor, cell.episodes, num_workers=cell.workers, seed=cell.seed,
                               progress=progress, description=cell.label)
    rate, se = success_rate(records)
    record = {
        "task": cell.task, "method": cell.method,
        "delay": cell.delay if isinstance(cell.delay, int) else repr(cell.delay), "seed": cell.seed,
        "episodes": len(records), "success_rate": rate, "success_se": se,
        "mean_return": sum(r.episode_return for r in records) / len(records),
        "starved_steps": sum(r.starved_steps for r in records),
        "horizon": cell.horizon, "execute": cell.execute, "action_noise": cell.action_noise,
        "noise_scale": cell.noise_scale,
        "description": method.description, "checkpoint": built.checkpoint,
    }
    if cell.estimator is not None:
        record["estimator"] = repr(cell.estimator)
        record.update(estimation_error(records))
    record["seconds"] = round(time.time() - start, 2)
    return record


def run_cells(cells: list[EvalCell], on_record: Callable[[dict], None], backend: str = "local",
              address: str | None = None) -> None:
    """Runs ``cells`` one after the other in this process (``"local"``) or as Ray tasks
    (``"ray"``, :mod:`rapac_rl.ray_backend`), passing each record to ``on_record`` as it finishes."""
    if backend == "ray":
        from rapac_rl.ray_backend import run_cells_on_ray

        run_cells_on_ray(cells, on_record, address=address)
        return
    from tqdm.auto import tqdm

    for cell in tqdm(cells, desc="cells"):
        on_record(run_cell(cell))


def estimation_error(records: list) -> dict:
    """Estimate minus true delay over the requests of ``records`` but each episode's first."""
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
