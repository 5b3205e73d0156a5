"""Evaluation results: an atomic, resumable JSON store, a summary table and a plot."""

from __future__ import annotations

import fcntl
import json
import math
import os
import statistics
import textwrap
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from rapac_rl.atomic_files import atomic_write, write_json_atomic
from rapac_rl.extras import extra_required


PROTOCOL = 6
"""The version of the evaluation protocol: how a cell's episodes run beyond what its settings say.

1 (records without a ``protocol`` entry): the collector reset its envs before seeding them, so
the first episode of every env copy started from an unseeded state; on gym/Pendulum-v1 that
state came from fresh OS entropy and no two runs gave the same numbers. 2: every episode
starts seeded. Kinetix resets draw no random numbers, so there protocol 1 gave protocol 2's
numbers (docs/eval.md, "Cell identity"). 3: the Kinetix port's fidelity fixes (poses at the
end of the physics step, the first non-zero substep's reward, h17_unicycle's gravity,
catcher_v3's collision pairs; docs/kinetix.md). 4: the Kinetix motors fade near a joint limit at
the pose the physics step starts from (they used the pose one position update before it), which
changes the five levels with limited motors. 5: the Kinetix thrusters push with a force that enters
the velocity after chipmunk's position update, turned with the body at the step's pose (they were an
impulse before the step, which moved the body a position update early), which changes the four
levels with thrusters. 6: the Kinetix motors' axial mass is the jointed shape's own inertia, not its
welded body's, and a level file's revolute gaps are closed at the start as jax2d's first physics
step closes them, which changes the four levels with a motor on a welded shape or a stored gap. Raise it with every change that alters the
numbers the same settings give (executor, rollouts, simulators, policies' sampling), and say
in :data:`CHANGED_BY` on which tasks it does.
"""

CHANGED_BY = {2: ("gym/", "robomimic/"), 3: ("kinetix/",),
              4: tuple(f"kinetix/{level}" for level in ("grasp_easy", "catapult", "mjc_half_cheetah",
                                                        "mjc_swimmer", "mjc_walker")),
              5: tuple(f"kinetix/{level}" for level in ("cartpole_thrust", "hard_lunar_lander", "chain_lander",
                                                        "catcher_v3")),
              6: tuple(f"kinetix/{level}" for level in ("mjc_half_cheetah", "mjc_walker", "h17_unicycle",
                                                        "catcher_v3"))}
"""Per protocol, the task prefixes on which it gives other numbers than the protocol before it."""

IDENTITY = ("task", "method", "delay", "seed", "episodes", "horizon", "execute", "action_noise",
            "noise_scale", "num_envs", "workers", "protocol", "checkpoints", "sampler", "estimator", "remote",
            "control_hz")
"""Everything that determines a cell's numbers; ``delay`` is a fixed delay or a delay model's ``repr``,
``checkpoints`` maps every file loaded to its SHA-256, ``sampler`` is ``--sampler`` (None: each
diffusion checkpoint's own), ``estimator`` the ``repr`` of the delay estimator whose estimates the
policy is told (None: the true delay, python -m rapac_rl.estimation_eval), ``remote`` the policy
server a wall-clock cell ran through (``--remote``; None: simulated delays) at ``control_hz`` steps
per second."""

LEGACY = {"protocol": 1, "noise_scale": 1.0, "num_envs": 25, "workers": 1, "sampler": None, "estimator": None,
          "remote": None, "control_hz": None}
"""What records written before an entry existed had for it: the defaults of their time."""


def identity_field(record: dict, name: str):
    """``record[name]``, or for a record written before that entry existed, the value it had."""
    return record[name] if name in record else LEGACY.get(name)


def differences(stored: dict, wanted: dict) -> list[str]:
    """The identity entries in which a stored record differs from the wanted cell ([] = the same cell).

    Checkpoints are compared on their hashes alone (a cell recorded in another checkout
    names them by other paths); a record older than checkpoint hashes (no ``checkpoints``)
    is compared on the checkpoint file it names; one of an older protocol counts as current on the tasks
    that no later protocol changed (:data:`CHANGED_BY`).
    """
    differ = []
    for name in IDENTITY:
        have, want = identity_field(stored, name), identity_field(wanted, name)
        if name == "checkpoints" and have is None:
            have, want = stored.get("checkpoint"), wanted.get("checkpoint")
        elif name == "checkpoints":  # the files' contents decide, not where a checkout keeps them
            have, want = sorted(have.values()), sorted(want.values())
        if name == "protocol" and same_numbers(stored["task"], have, want):
            have = want
        if have != want:
            differ.append(name)
    return differ


def same_numbers(task: str, protocol: int, other: int) -> bool:
    """Whether ``task``'s cells come out the same under two protocol versions."""
    low, high = sorted((protocol, other))
    return not any(task.startswith(CHANGED_BY.get(version, ())) for version in range(low + 1, high + 1))


def is_legacy(record: dict) -> bool:
    """Written before cells recorded their checkpoints' hashes and the protocol version."""
    return "protocol" not in record


class ResultStore:
    """The records of ``DIR/results.json``, one per cell (:data:`IDENTITY`).

    Every added record is written at once, so an interrupted sweep resumes by skipping the
    cells already present. Adding re-reads the file under a lock on its folder (no lock file
    is left behind), so sweeps of different tasks may share one store without losing each
    other's records. A record is reused only for a cell identical in every :data:`IDENTITY`
    entry; cells that differ in any of them are kept side by side.

    Examples:
        >>> import tempfile
        >>> store = ResultStore(tempfile.mkdtemp() + "/results.json")
        >>> cell = {"task": "gym/Pendulum-v1", "method": "naive", "delay": 2, "seed": 0, "episodes": 50,
        ...         "horizon": 8, "execute": 4, "action_noise": 0.3, "noise_scale": 1.0, "num_envs": 25,
        ...         "workers": 1, "protocol": PROTOCOL, "checkpoints": {}}
        >>> store.add(cell | {"success_rate": 0.7})
        >>> store.find(cell)["success_rate"], store.find(cell | {"episodes": 10})
        (0.7, None)
        >>> [(r["episodes"], names) for r, names in store.variants(cell | {"episodes": 10})]
        [(50, ['episodes'])]
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._load(json.loads(self.path.read_text()) if self.path.exists() else [])

    def _load(self, records: list[dict]) -> None:
        self.records = records
        self._slots: dict[tuple, list[dict]] = defaultdict(list)
        for r in records:
            self._slots[_slot(r)].append(r)

    def find(self, cell: dict) -> dict | None:
        """The record of ``cell``, or None."""
        return next((r for r in self._slots.get(_slot(cell), []) if not differences(r, cell)), None)

    def variants(self, cell: dict) -> list[tuple[dict, list[str]]]:
        """The records of the same task, method, delay and seed made with other settings, each with
        the identity entries that differ."""
        return [(r, d) for r in self._slots.get(_slot(cell), []) if (d := differences(r, cell))]

    def add(self, record: dict) -> None:
        """Stores ``record``, replacing the record of the same cell."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with _locked(self.path.parent):
            stored = json.loads(self.path.read_text()) if self.path.exists() else []
            self._load([r for r in stored if differences(r, record)] + [record])
            write_json_atomic(self.path, self.records)


def _slot(record: dict) -> tuple:
    return tuple(record[k] for k in IDENTITY[:4])


@contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """An exclusive lock on ``folder`` itself, held for the block."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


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


def _ordered_rows(summary: dict, labels: dict[str, str]) -> list[tuple[str, str]]:
    """(task, method) rows: tasks sorted with the mean last, methods in ``labels``' order, then the rest."""
    order = {m: i for i, m in enumerate(labels)}
    rows = {(t, m) for t, m, _ in summary}
    return sorted(rows, key=lambda tm: (tm[0] == "mean", tm[0], order.get(tm[1], len(order)), tm[1]))


def format_table(summary: dict, delays: list[int], labels: dict[str, str] | None = None) -> str:
    """Rows (task, method), columns delays, cells ``mean [se]``, or ``mean +- std [se]`` with several seeds.

    Args:
        labels: method id -> the name to show, in the order to show them (default: the ids, sorted).

    Examples:
        >>> summary = summarize([{"task": "t", "method": "rapac", "delay": 0, "seed": 0, "episodes": 100,
        ...                       "success_rate": 0.9}])
        >>> print(format_table(summary, [0], {"rapac": "RAPAC-DP"}).splitlines()[1])
        t  RAPAC-DP    0.900 [0.030]
    """
    labels = labels or {}
    rows = _ordered_rows(summary, labels)
    several = max(s["seeds"] for s in summary.values()) > 1
    column = 22 if several else 15
    names = {(t, m): f"{t}  {labels.get(m, m)}" for t, m in rows}
    width = max(map(len, names.values())) + 2
    lines = ["".ljust(width) + "".join(f"d={d}".rjust(column) for d in delays)]
    for row in rows:
        cells = []
        for d in delays:
            s = summary.get((*row, d))
            spread = f" +-{s['std']:.3f}" if s and several else ""
            cells.append((f"{s['mean']:.3f}{spread} [{s['se']:.3f}]" if s else "-").rjust(column))
        lines.append(names[row].ljust(width) + "".join(cells))
    first = next(iter(summary.values()))
    spread = f"mean +- std across {first['seeds']} seeds" if several else "one seed"
    lines.append(f"success rate: {spread} [binomial standard error over all {first['episodes']} episodes of a cell]")
    return "\n".join(lines)


def standard_error(rate: float, episodes: int) -> float:
    """Binomial standard error of a success rate measured over ``episodes`` episodes."""
    return math.sqrt(max(rate * (1 - rate), 0.0) / episodes)


MARKERS = "osD^vP*X"


def plot_success_vs_delay(summary: dict, path: Path, title: str, labels: dict[str, str] | None = None) -> None:
    """Writes :func:`draw_success_vs_delay`'s figure to ``path`` (atomically)."""
    fig = draw_success_vs_delay(summary, title, labels)
    import matplotlib.pyplot as plt

    with atomic_write(path) as tmp:
        fig.savefig(tmp)
    plt.close(fig)


def draw_success_vs_delay(summary: dict, title: str, labels: dict[str, str] | None = None):
    """Success versus delay per method, one panel per task (the equal-weight task mean first
    when there are several); returns the matplotlib figure.

    Each method is a line with its own marker and a small horizontal offset, so that methods
    with equal rates stay visible side by side, with standard-error bars.

    Args:
        labels: method id -> the name to show, in the order to show them (default: the ids, sorted).
    """
    with extra_required("plot"):
        import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = labels or {}
    tasks = sorted({t for t, _, _ in summary}, key=lambda t: (t != "mean", t))
    columns = min(4, len(tasks))
    rows = -(-len(tasks) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.4 * columns, 3.4 * rows + 0.6), dpi=110, squeeze=False)
    methods = list(dict.fromkeys(m for _, m in _ordered_rows(summary, labels)))
    step = 0.3 / max(1, len(methods) - 1)
    for ax, task in zip(axes.flat, tasks):
        ax.set_xticks(sorted({d for t, _, d in summary if t == task}))
        for i, method in enumerate(methods):
            delays = sorted(d for t, m, d in summary if t == task and m == method)
            if not delays:
                continue
            cells = [summary[(task, method, d)] for d in delays]
            offset = (i - (len(methods) - 1) / 2) * step
            ax.errorbar([d + offset for d in delays], [c["mean"] for c in cells], yerr=[c["se"] for c in cells],
                        marker=MARKERS[i % len(MARKERS)], markersize=5, capsize=2, color=f"C{i}",
                        label=labels.get(method, method))
        name = f"mean of {len(tasks) - 1} tasks" if task == "mean" else task
        ax.set(xlabel="inference delay d (control steps)", ylabel="success rate", ylim=(-0.03, 1.03), title=name)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(tasks):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize="small")
    width = int(fig.get_figwidth() * 11)  # characters of a medium-size title line across the figure
    fig.suptitle("\n".join(textwrap.fill(line, width) for line in title.splitlines()), fontsize="medium")
    fig.tight_layout()
    return fig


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
    averages = {(method, name): delay_range_average(records, method, delays)
                for _, method in rows for name, delays in ranges}
    seeds_seen = sorted({len(per_seed) for per_seed in averages.values() if per_seed})
    several = bool(seeds_seen) and seeds_seen[-1] > 1
    width = max(len(label) for label, _ in rows) + 2
    lines = ["Method".ljust(width) + "".join(name.rjust(16) for name, _ in ranges)]
    for label, method in rows:
        cells = []
        for name, _ in ranges:
            per_seed = averages[(method, name)]
            if per_seed:
                mean, std = _mean_std([100 * v for v in per_seed.values()])
                cells.append((f"{mean:.1f} +- {std:.1f}" if several else f"{mean:.1f}").rjust(16))
            else:
                cells.append("-".rjust(16))
        lines.append(label.ljust(width) + "".join(cells))
    spread = f"then mean +- std across {'/'.join(map(str, seeds_seen))} seeds" if several else "one seed"
    lines.append(f"success rate (%): within each seed averaged over tasks and delays, {spread}")
    return "\n".join(lines)
