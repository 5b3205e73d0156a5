"""Plots training loss curves (the CSV logs of ``python -m rapac_rl.train``) against the optimizer step.

    python scripts/plot_loss.py results/robomimic/training/can_seed0_base_loss.csv --out docs/images/results/loss.png

Each CSV has rows ``step,loss`` (``OUT/<kind>/scalars/loss.csv``); the plot shows every
logged loss and its moving average over ``--window`` logged points, on a log scale.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path


def read_loss(path: Path) -> tuple[list[int], list[float]]:
    """The steps and losses of one CSV log."""
    with open(path, newline="") as f:
        rows = [(int(float(step)), float(loss)) for step, loss in csv.reader(f)]
    if not rows:
        raise SystemExit(f"error: {path} holds no logged losses")
    steps, losses = zip(*rows)
    return list(steps), list(losses)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python scripts/plot_loss.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("csv", nargs="+", type=Path, help="loss.csv files")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--window", type=int, default=5, help="moving-average window in logged points (default: 5)")
    parser.add_argument("--title", default="training loss")
    args = parser.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rapac_rl.atomic_files import atomic_write

    fig, ax = plt.subplots(figsize=(6, 3.5))
    for path in args.csv:
        steps, losses = read_loss(path)
        w = max(1, args.window)
        smooth = [sum(losses[max(0, i - w + 1):i + 1]) / len(losses[max(0, i - w + 1):i + 1]) for i in range(len(losses))]
        line, = ax.plot(steps, smooth, label=path.stem)
        ax.plot(steps, losses, color=line.get_color(), alpha=0.25, linewidth=0.8)
    ax.set(xlabel="optimizer step", ylabel="loss (log scale)", yscale="log", title=args.title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(args.out) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
