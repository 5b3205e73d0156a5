"""``python -m rapac_rl.eval --backend ray``: the same cells and numbers as in process, and a
killed worker's cell retried, on a local Ray (2 CPUs) that the tests start."""

from __future__ import annotations

import functools
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import pytest

from rapac_rl.cli.eval import build_parser, main, plan, run_cell

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.slow  # about 40 s: a local Ray starts and runs Kinetix cells


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    # the test's own cell runner must reach the workers by value: they cannot import tests/
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    ray.shutdown()


# Kinetix cells from the shipped checkpoints: a seeded cell gives the same numbers wherever it runs
def sweep(out, *extra):
    return main(["--task", "kinetix/cartpole_thrust", "--delays", "1,3", "--seeds", "0", "--episodes", "6",
                 "--num-envs", "3", "--methods", "naive,rapac", "--out", str(out), *extra])


def small_cell(out: Path) -> tuple[dict, object]:
    """A cell of 4 episodes (naive, d = 2) and the checked arguments it runs with."""
    work = plan(build_parser().parse_args(["--methods", "naive", "--delays", "2", "--episodes", "4",
                                           "--num-envs", "2", "--out", str(out)]))
    return work.cells[0], work.args


def without_seconds(path: Path) -> dict:
    records = json.loads(path.read_text())
    return {(r["method"], r["delay"], r["seed"]): {k: v for k, v in r.items() if k != "seconds"} for r in records}


def test_ray_sweep_gives_the_in_process_cells_and_numbers(tmp_path, local_ray):
    assert sweep(tmp_path / "local") == 0
    assert sweep(tmp_path / "ray", "--backend", "ray") == 0
    local, remote = without_seconds(tmp_path / "local" / "results.json"), without_seconds(tmp_path / "ray" / "results.json")
    assert len(local) == 4 and remote == local
    assert len({r["success_rate"] for r in local.values()}) > 1, "cells must differ for the comparison to mean anything"
    before = (tmp_path / "ray" / "results.json").read_text()
    assert sweep(tmp_path / "ray", "--backend", "ray") == 0, "a finished sweep resumes with nothing to do"
    assert (tmp_path / "ray" / "results.json").read_text() == before


def killed_once(marker: str, cell: dict, args, progress: bool) -> dict:
    """The first time (leaving ``marker``) its worker process is killed half a second into the
    cell, while it loads the policy or runs episodes; afterwards it runs the cell."""
    if not os.path.exists(marker):
        Path(marker).write_text(str(os.getpid()))
        threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGKILL)).start()
        run_cell(cell, args, progress)
        time.sleep(60)  # a cell faster than the timer still dies before it returns
    return run_cell(cell, args, progress)


def test_killed_worker_cell_is_retried_not_lost(tmp_path, local_ray):
    from rapac_rl.ray_backend import run_cells_on_ray

    cell, args = small_cell(tmp_path)
    marker = tmp_path / "killed"
    records = []
    run_cells_on_ray([cell], records.append, args, runner=functools.partial(killed_once, str(marker)), progress=False)
    assert marker.exists(), "the first attempt's worker was killed"
    assert len(records) == 1
    expected = run_cell(cell, args, progress=False)
    assert {k: v for k, v in records[0].items() if k != "seconds"} == {k: v for k, v in expected.items() if k != "seconds"}


def test_killed_worker_without_retries_fails_clearly(tmp_path, local_ray):
    from rapac_rl.ray_backend import run_cells_on_ray

    cell, args = small_cell(tmp_path)
    with pytest.raises(RuntimeError, match="cell kinetix/cartpole_thrust naive d=2 seed=0 failed on Ray"):
        run_cells_on_ray([cell], [].append, args, runner=functools.partial(killed_once, str(tmp_path / "killed")),
                         max_retries=0, progress=False)
