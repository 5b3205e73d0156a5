"""Evaluation results: an atomic, resumable JSON store, a summary table and a plot."""

from __future__ import annotations

import json
import math
import os
import statistics
import tempfile
from collections import defaultdict
from pathlib import Path


def write_json_atomic(path: Path, data) -> None:
    """Writes ``data`` as JSON so that a crash leaves either the old or the new file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


class ResultStore:
    """The records of ``DIR/results.json``, one per (task, method, delay, seed) cell.

    Every added record is written at once, so an interrupted sweep resumes by skipping
    the cells already present.
    """

    CELL = ("task", "method", "delay", "seed")

    def __init__(self, path: Path):
        self.path = Path(path)
        self.records: list[dict] = json.loads(self.path.read_text()) if self.path.exists() else []

    def key(self, record: dict) -> tuple:
        return tuple(record[k] for k in self.CELL)

    def has(self, **cell) -> bool:
        wanted = tuple(cell[k] for k in self.CELL)
        return any(self.key(r) == wanted for r in self.records)

    def add(self, record: dict) -> None:
        self.records = [r for r in self.records if self.key(r) != self.key(record)] + [record]
        write_json_atomic(self.path, self.records)


def _mean_std(values: list[float]) -> tuple[float, float]:
    return statistics.fmean(values), (statistics.stdev(values) if len(values) > 1 else 0.0)


def summarize(records: list[dict]) -> dict[tuple[str, str, int], dict]:
    """Per (task, method, delay): mean and std across seeds, seeds, episodes in all, and the
    binomial standard error of the mean over those episodes.

    With several tasks, a task ``"mean"`` is added: the equal-weight task mean, averaged
    within each seed first.
    """
    cells: dict[tuple, dict[int, float]] = defaultdict(dict)
    episodes: dict[tuple, int] = defaultdict(int)
    for r in records:
        cells[(r["task"], r["method"], r["delay"])][r["seed"]] = r["success_rate"]
        episodes[(r["task"], r["method"], r["delay"])] += r["episodes"]
    tasks = sorted({t for t, _, _ in cells})
    if len(tasks) > 1:
        for method, delay in sorted({(m, d) for _, m, d in cells}):
            seeds = set.intersection(*(set(cells.get((t, method, delay), {})) for t in tasks))
            if seeds:
                cells[("mean", method, delay)] = {
                    s: statistics.fmean(cells[(t, method, delay)][s] for t in tasks) for s in seeds
                }
                episodes[("mean", method, delay)] = sum(episodes[(t, method, delay)] for t in tasks)
    out = {}
    for key, by_seed in cells.items():
        mean, std = _mean_std(list(by_seed.values()))
        out[key] = {
            "mean": mean, "std": std, "seeds": len(by_seed), "episodes": episodes[key],
            "se": standard_error(mean, episodes[key]),
        }
    return out


def format_table(summary: dict, delays: list[int]) -> str:
    """Rows (task, method), columns delays, cells ``mean +- std [se]``."""
    rows = sorted({(t, m) for t, m, _ in summary}, key=lambda tm: (tm[0] == "mean", tm))
    width = max(len(f"{t}  {m}") for t, m in rows) + 2
    lines = ["".ljust(width) + "".join(f"d={d}".rjust(22) for d in delays)]
    for task, method in rows:
        cells = []
        for d in delays:
            s = summary.get((task, method, d))
            text = f"{s['mean']:.3f} +-{s['std']:.3f} [{s['se']:.3f}]" if s else "-"
            cells.append(text.rjust(22))
        lines.append(f"{task}  {method}".ljust(width) + "".join(cells))
    first = next(iter(summary.values()))
    lines.append(
        f"success rate: mean +- std across {first['seeds']} seed(s) [binomial standard error over "
        f"all {first['episodes']} episodes of a cell]"
    )
    return "\n".join(lines)


def standard_error(rate: float, episodes: int) -> float:
    """Binomial standard error of a success rate measured over ``episodes`` episodes."""
    return math.sqrt(max(rate * (1 - rate), 0.0) / episodes)


def plot_success_vs_delay(summary: dict, task: str, path: Path, title: str) -> None:
    """Success versus delay per method: mean line, std band across seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=120)
    ax.set_xticks(sorted({d for t, _, d in summary if t == task}))
    for method in sorted({m for t, m, _ in summary if t == task}):
        delays = sorted(d for t, m, d in summary if t == task and m == method)
        mean = [summary[(task, method, d)]["mean"] for d in delays]
        std = [summary[(task, method, d)]["std"] for d in delays]
        ax.plot(delays, mean, marker="o", label=method)
        ax.fill_between(delays, [m - s for m, s in zip(mean, std)], [m + s for m, s in zip(mean, std)], alpha=0.2)
    ax.set(xlabel="inference delay d (control steps)", ylabel="success rate", ylim=(-0.02, 1.02), title=title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)
