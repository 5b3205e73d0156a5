"""Evaluation results: an atomic, resumable JSON store, a summary table and a plot."""

from __future__ import annotations

import fcntl
import json
import math
import statistics
from collections import defaultdict
from pathlib import Path

from rapac_rl.atomic_files import atomic_write


def write_json_atomic(path: Path, data) -> None:
    """Writes ``data`` as JSON so that a crash leaves either the old or the new file."""
    with atomic_write(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1))


class ResultStore:
    """The records of ``DIR/results.json``, one per (task, method, delay, seed, noise scale) cell.

    Every added record is written at once, so an interrupted sweep resumes by skipping
    the cells already present. Adding re-reads the file under a lock, so sweeps of
    different tasks may share one store without losing each other's records.
    """

    CELL = ("task", "method", "delay", "seed", "noise_scale")
    DEFAULTS = {"noise_scale": 1.0}
    """Entries of the cell that records written before they existed lack, with the value they had."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.records: list[dict] = self._read()

    def _read(self) -> list[dict]:
        return json.loads(self.path.read_text()) if self.path.exists() else []

    def field(self, record: dict, name: str):
        """``record[name]``, or for a record written before that entry existed, the value it had."""
        return record[name] if name in record else self.DEFAULTS[name]

    def key(self, record: dict) -> tuple:
        return tuple(self.field(record, k) for k in self.CELL)

    def has(self, **cell) -> bool:
        wanted = self.key(cell)
        return any(self.key(r) == wanted for r in self.records)

    def add(self, record: dict) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path.with_name(self.path.name + ".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            self.records = [r for r in self._read() if self.key(r) != self.key(record)] + [record]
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


def plot_success_vs_delay(summary: dict, path: Path, title: str) -> None:
    """Success versus delay per method: mean line and std band across seeds, one panel per
    task (the equal-weight task mean first when there are several)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({t for t, _, _ in summary}, key=lambda t: (t != "mean", t))
    columns = min(4, len(tasks))
    rows = -(-len(tasks) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.2 * rows), dpi=110, squeeze=False)
    methods = sorted({m for _, m, _ in summary})
    for ax, task in zip(axes.flat, tasks):
        ax.set_xticks(sorted({d for t, _, d in summary if t == task}))
        for i, method in enumerate(methods):
            delays = sorted(d for t, m, d in summary if t == task and m == method)
            if not delays:
                continue
            mean = [summary[(task, method, d)]["mean"] for d in delays]
            std = [summary[(task, method, d)]["std"] for d in delays]
            ax.plot(delays, mean, marker="o", color=f"C{i}", label=method)
            ax.fill_between(delays, [m - s for m, s in zip(mean, std)], [m + s for m, s in zip(mean, std)],
                            color=f"C{i}", alpha=0.2)
        name = f"mean of {len(tasks) - 1} tasks" if task == "mean" else task
        ax.set(xlabel="inference delay d (control steps)", ylabel="success rate", ylim=(-0.02, 1.02), title=name)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(tasks):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize="small")
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_write(path) as tmp:
        fig.savefig(tmp)
    plt.close(fig)


def delay_range_average(records: list[dict], method: str, delays: list[int]) -> dict[int, float]:
    """Per seed: the success rate averaged equally over every task and the given delays.

    Only seeds that have every (task, delay) cell of ``method`` count.
    """
    rows = [r for r in records if r["method"] == method and r["delay"] in delays]
    tasks = {r["task"] for r in rows}
    by_seed: dict[int, dict[tuple, float]] = defaultdict(dict)
    for r in rows:
        by_seed[r["seed"]][(r["task"], r["delay"])] = r["success_rate"]
    need = len(tasks) * len(set(delays))
    return {s: statistics.fmean(cells.values()) for s, cells in by_seed.items() if len(cells) == need}


def format_ablation_table(
    records: list[dict], rows: list[tuple[str, str]], low: list[int], high: list[int], selected: list[int]
) -> str:
    """The paper's Table I layout: delay-range averages and selected delays, in percent.

    Args:
        rows: (label, method) in table order.
        low, high: the two halves of the delay range; their union is "Overall".
        selected: representative delays shown on their own.
    """
    ranges = [
        (f"Low ({low[0]}-{low[-1]})", low),
        (f"High ({high[0]}-{high[-1]})", high),
        (f"Overall ({low[0]}-{high[-1]})", low + high),
        *[(f"d={d}", [d]) for d in selected],
    ]
    width = max(len(label) for label, _ in rows) + 2
    lines = ["Method".ljust(width) + "".join(name.rjust(16) for name, _ in ranges)]
    seeds_seen = set()
    for label, method in rows:
        cells = []
        for _, delays in ranges:
            per_seed = delay_range_average(records, method, delays)
            seeds_seen.add(len(per_seed))
            if per_seed:
                mean, std = _mean_std([100 * v for v in per_seed.values()])
                cells.append(f"{mean:.1f} +- {std:.1f}".rjust(16))
            else:
                cells.append("-".rjust(16))
        lines.append(label.ljust(width) + "".join(cells))
    lines.append(
        f"success rate (%): within each seed averaged over tasks and delays, then mean +- std across "
        f"{'/'.join(str(n) for n in sorted(seeds_seen))} seed(s)"
    )
    return "\n".join(lines)
