"""Evaluation cells as Ray tasks: ``python -m rapac_rl.eval ... --backend ray [--address auto]``.

Every cell is one Ray task that returns its record; the driver adds each record to the
result store as it comes back, so the store stays the single, atomically written,
resumable results file whatever the number of machines. A task whose worker dies (a
killed process, a lost node) is retried by Ray up to ``max_retries`` times; an error
raised by the cell itself (a missing checkpoint) is not retried: it stops the sweep, and
the cells finished before it stay in the store.

The workers run in the driver's working directory, so relative ``--checkpoints`` and
``--out`` paths mean the same there (on a cluster of several machines that folder and
rapac_rl must exist on every node, e.g. on a shared file system).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Sequence

from rapac_rl.cli.eval import cell_label, run_cell

INSTALL_HINT = "pip install 'rapac-rl[ray]' (or pip install ray)"

Runner = Callable[[dict, argparse.Namespace, bool], dict]
"""Runs one cell in a worker: ``runner(cell, args, progress) -> record`` (:func:`rapac_rl.eval.run_cell`)."""


def import_ray():
    """The ``ray`` module, or a clear error naming the extra that provides it."""
    try:
        import ray
    except ImportError:
        raise SystemExit(f"--backend ray needs Ray, the optional extra [ray]: {INSTALL_HINT}") from None
    return ray


def _run_in(cwd: str, runner: Runner, cell: dict, args: argparse.Namespace) -> dict:
    import torch

    os.chdir(cwd)
    torch.set_num_threads(args.threads)
    return runner(cell, args, False)


def run_cells_on_ray(
    cells: Sequence[dict],
    on_record: Callable[[dict], None],
    args: argparse.Namespace,
    *,
    address: str | None = None,
    runner: Runner = run_cell,
    max_retries: int = 3,
    progress: bool = True,
) -> None:
    """Runs ``cells`` as Ray tasks and passes each record to ``on_record`` as it finishes.

    Args:
        cells: the cells to run (:func:`rapac_rl.eval.make_cell`).
        on_record: called in this process with each record, in the order they finish.
        args: what the runner needs beside the cell: ``checkpoints`` and ``threads`` (torch
            threads per worker).

    Keyword Args:
        address: the Ray cluster to join (``"auto"``: the local ``ray start`` cluster);
            None starts a local Ray for the sweep, unless this process already runs one.
        runner: runs one cell in a worker.
        max_retries: how many times a cell whose worker died is run again.
        progress: show a progress bar over the cells.
    """
    from rapac_rl.progress import progress_bar

    ray = import_ray()
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(max_retries=max_retries, retry_exceptions=False)(_run_in)
        pending = {task.options(num_cpus=cell["workers"]).remote(os.getcwd(), runner, cell, args): cell
                   for cell in cells}
        bar = progress_bar(len(pending), "cells (ray)", disable=not progress)
        while pending:
            (done,), _ = ray.wait(list(pending), num_returns=1)
            cell = pending.pop(done)
            try:
                record = ray.get(done)
            except ray.exceptions.RayError as error:
                for ref in pending:
                    ray.cancel(ref)
                raise RuntimeError(f"cell {cell_label(cell)} failed on Ray: {error}") from error
            on_record(record)
            bar.update(1)
        bar.close()
    finally:
        if started:
            ray.shutdown()
