"""``python -m rapac_rl.estimation_eval``: success rate versus delay-estimation error.

The true delay of every request is drawn from a delay model (uniform over 1..3 steps, or
a heavy-tailed round-trip trace replayed by ``TraceDelay``); the policy is told an
estimate instead (``DelayedActionChunk(estimator=...)``): the true delay with a simulated
error (bias -1, 0, +1 steps, with and without noise) or a deployable estimator (a
constant, the last measured delay, a quantile of the recent ones). Every cell (task,
method, delay model, estimator, seed) runs ``--episodes`` episodes and is appended to
``OUT/results.json`` as soon as it finishes; a rerun skips finished cells. A table is
printed and written to ``OUT/table.md``, and ``OUT/success_vs_estimation_error.png`` is drawn.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from typing import TYPE_CHECKING

from rapac_rl.arguments import ArgumentParser, fail
from rapac_rl.cli.eval import DEFAULT_CHECKPOINTS, DEFAULT_TASK, add_backend_arguments, check_backend

if TYPE_CHECKING:
    from rapac_rl.transforms import DelayEstimator, DelayModel

CONTROL_PERIOD_S = 1 / 30
"""Kinetix's control rate, 30 Hz."""


def heavy_tailed_trace(n: int = 2000, seed: int = 0) -> list[float]:
    """Synthetic round trips in seconds: 20 ms plus a log-normal queueing and compute time
    (median 25 ms), capped at 4 control periods (d_max = 4 at 30 Hz).

    At 30 Hz 18 % of them take 1 step, 63 % 2, 15 % 3 and 4 % 4.
    """
    import torch

    z = torch.randn(n, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
    latencies = (0.020 + 0.025 * torch.exp(0.7 * z)).clamp(max=4 * CONTROL_PERIOD_S)
    return [round(float(x), 6) for x in latencies]


DELAY_MODELS = ("uniform 1-3", "trace (heavy tail)")
"""The labels of the true-delay conditions (:func:`delay_models` builds them)."""


def delay_models() -> dict[str, DelayModel]:
    """The true-delay conditions, by label."""
    from rapac_rl.transforms import TraceDelay, UniformDelay

    trace = TraceDelay(heavy_tailed_trace(), control_period_s=CONTROL_PERIOD_S)
    return dict(zip(DELAY_MODELS, (UniformDelay(1, 3), trace), strict=True))


SIMULATED_NOISE = 0.7
"""Std in steps of the noisy simulated estimates: about half of them off by one step or more."""
SIMULATED_ERRORS = [(bias, noise) for noise in (0.0, SIMULATED_NOISE) for bias in (-1, 0, 1)]
ESTIMATORS = (*(f"true {bias:+d}" + (f" ~{noise:g}" if noise else "") for bias, noise in SIMULATED_ERRORS),
              "constant 0", "constant 2", "last", "median of 16", "q0.9 of 16")
"""The labels of the estimators compared: simulated errors first, then deployable estimators."""


def estimators() -> dict[str, DelayEstimator]:
    """The estimators compared, by label."""
    from rapac_rl.transforms import ConstantDelay, LastDelay, OracleDelay, QuantileDelay

    simulated = [OracleDelay(bias=bias, noise=noise) for bias, noise in SIMULATED_ERRORS]
    deployable = [ConstantDelay(0), ConstantDelay(2), LastDelay(initial=2), QuantileDelay(0.5, window=16, initial=2),
                  QuantileDelay(0.9, window=16, initial=3)]
    return dict(zip(ESTIMATORS, simulated + deployable, strict=True))


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="python -m rapac_rl.estimation_eval",
        description=__doc__.split("\n\n")[0] + "\n\n" + __doc__.split("\n\n")[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--task", default=DEFAULT_TASK, help="a kinetix/<level> (default: %(default)s)")
    parser.add_argument("--methods", default="naive,rapac", help="comma-separated methods (default: %(default)s)")
    parser.add_argument("--delay-models", default=",".join(DELAY_MODELS),
                        help=f"comma-separated true-delay conditions among {list(DELAY_MODELS)} (default: all)")
    parser.add_argument("--estimators", default=",".join(ESTIMATORS),
                        help=f"comma-separated estimators among {list(ESTIMATORS)} (default: all)")
    parser.add_argument("--seed", type=int, default=0,
                        help="the checkpoints' training seed and the rollout seed (default: %(default)s)")
    parser.add_argument("--episodes", type=int, default=100, help="episodes per cell (default: %(default)s)")
    parser.add_argument("--num-envs", type=int, default=25, help="env copies (default: %(default)s)")
    parser.add_argument("--checkpoints", type=Path, default=DEFAULT_CHECKPOINTS,
                        help="trained policies, as in python -m rapac_rl.eval (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=Path("runs/delay_estimation"),
                        help="output folder (default: %(default)s)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads per process (default: %(default)s)")
    add_backend_arguments(parser)
    return parser


def pick(text: str, available: dict, flag: str) -> dict:
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in available]
    if unknown or not names:
        raise fail(f"{flag}: unknown {unknown or text!r}; available: {list(available)}")
    return {n: available[n] for n in names}


def format_table(rows: list[dict], models: dict, chosen: dict, methods: list[str]) -> str:
    """Markdown: rows estimators, columns (delay model, method): success +- se, and the measured error."""
    header = ["estimator"] + [f"{m} {label}" for label in models for m in methods] + \
             [f"error {label}" for label in models]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    by_cell = {(r["delay"], r["estimator"], r["method"]): r for r in rows}
    for name, estimator in chosen.items():
        cells = [name]
        for model in models.values():
            for method in methods:
                r = by_cell.get((repr(model), repr(estimator), method))
                cells.append(f"{r['success_rate']:.3f} ± {r['success_se']:.3f}" if r else "-")
        for model in models.values():
            r = by_cell.get((repr(model), repr(estimator), methods[0]))
            cells.append(f"{r['estimate_error_mean']:+.2f} ({r['late_fraction']:.0%} late, "
                         f"{r['early_fraction']:.0%} early)" if r else "-")
        lines.append("| " + " | ".join(cells) + " |")
    episodes = sorted({r["episodes"] for r in rows})
    lines.append("")
    lines.append(f"Success rate ± binomial standard error over {'/'.join(map(str, episodes))} episodes per cell; "
                 "error: mean estimate minus true delay (steps) over all requests but each episode's first, "
                 f"measured in the {methods[0]} cell.")
    return "\n".join(lines)


def plot(rows: list[dict], models: dict, chosen: dict, methods: list[str], path: Path) -> None:
    """Success versus the measured mean estimation error, one panel per delay model."""
    from rapac_rl.atomic_files import atomic_write
    from rapac_rl.extras import extra_required

    with extra_required("plot"):
        import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    from rapac_rl.transforms import OracleDelay

    by_cell = {(r["delay"], r["estimator"], r["method"]): r for r in rows}
    fig, axes = plt.subplots(1, len(models), figsize=(5.2 * len(models), 3.8), dpi=110, squeeze=False)
    markers = "os^vDPX*"
    deployable = [(n, e) for n, e in chosen.items() if not isinstance(e, OracleDelay)]
    for ax, (label, model) in zip(axes.flat, models.items()):
        for i, method in enumerate(methods):
            for noise, style in ((0.0, "-"), (SIMULATED_NOISE, "--")):
                line = [by_cell.get((repr(model), repr(e), method)) for n, e in chosen.items()
                        if isinstance(e, OracleDelay) and e.noise == noise]
                line = [r for r in line if r]
                if line:
                    ax.errorbar([r["estimate_error_mean"] for r in line], [r["success_rate"] for r in line],
                                yerr=[r["success_se"] for r in line], color=f"C{i}", linestyle=style, marker=".",
                                capsize=2)
            for j, (name, estimator) in enumerate(deployable):
                r = by_cell.get((repr(model), repr(estimator), method))
                if r:
                    ax.errorbar(r["estimate_error_mean"], r["success_rate"], yerr=r["success_se"], color=f"C{i}",
                                marker=markers[j % len(markers)], linestyle="none", markersize=6, capsize=2)
        ax.axvline(0, color="grey", linewidth=0.5)
        ax.set(xlabel="mean estimate - true delay (control steps)", ylabel="success rate", ylim=(-0.02, 1.02),
               title=f"true delay: {label}")
        ax.grid(alpha=0.3)
    handles = [Line2D([], [], color=f"C{i}", linewidth=3, label=method) for i, method in enumerate(methods)]
    handles += [Line2D([], [], color="k", marker=".", label="true delay + bias (-1, 0, +1)"),
                Line2D([], [], color="k", marker=".", linestyle="--", label=f"... + N(0, {SIMULATED_NOISE:g}) noise")]
    handles += [Line2D([], [], color="k", marker=markers[j % len(markers)], linestyle="none", label=name)
                for j, (name, _) in enumerate(deployable)]
    axes.flat[-1].legend(handles=handles, fontsize="small", loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.tight_layout()
    with atomic_write(path) as tmp:
        fig.savefig(tmp, bbox_inches="tight")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.episodes < 1:
        raise fail(f"--episodes must be >= 1, got {args.episodes}")
    if not args.task.startswith("kinetix/"):
        raise fail(f"--task must be a kinetix/<level> (its 30 Hz control rate sets the trace), got {args.task!r}")
    check_backend(args)
    import torch

    from rapac_rl.atomic_files import atomic_write
    from rapac_rl.cli.eval import Plan, cells_to_run, checkpoint_hashes, make_cell, run_cells
    from rapac_rl.methods import methods_for
    from rapac_rl.profiles import profile
    from rapac_rl.results import ResultStore

    torch.set_num_threads(args.threads)
    models = pick(args.delay_models, delay_models(), "--delay-models")
    chosen = pick(args.estimators, estimators(), "--estimators")
    methods = [m for m in args.methods.split(",") if m]
    unknown = [m for m in methods if m not in methods_for(args.task)]
    if unknown:
        raise fail(f"unknown method(s) {unknown}; available: {sorted(methods_for(args.task))}")
    # the settings python -m rapac_rl.eval's cells are made of, at this study's defaults
    args.horizon, args.execute = profile(args.task).horizon, profile(args.task).execute
    args.seeds, args.action_noise, args.noise_scale, args.workers, args.sampler = [args.seed], None, None, 1, None
    task, args.task = args.task, [args.task]
    hashes = checkpoint_hashes(args, methods)
    cells = [make_cell(args, hashes, task, method, model, args.seed, estimator)
             for model in models.values() for estimator in chosen.values() for method in methods]
    store = ResultStore(args.out / "results.json")
    run_cells(Plan(args.task, methods, cells, args.out, args), store, cells_to_run(store, cells))
    rows = [store.find(c) for c in cells]
    table = format_table(rows, models, chosen, methods)
    print(table)
    with atomic_write(args.out / "table.md") as tmp:
        tmp.write_text(table + "\n")
    figure = args.out / "success_vs_estimation_error.png"
    plot(rows, models, chosen, methods, figure)
    print(f"results: {store.path}\ntable: {args.out / 'table.md'}\nplot: {figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
