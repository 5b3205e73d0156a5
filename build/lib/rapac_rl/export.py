"""``python -m rapac_rl.export``: copy trained checkpoints without their training state.

    python -m rapac_rl.export --task kinetix/cartpole_thrust --seeds 0 --source checkpoints --dest pretrained

copies ``SOURCE/<task>/seed<s>/<trained>/final.pt`` to the same place under ``DEST`` for
every trained method found, dropping the optimizer and RNG state (a third of the size
of a final checkpoint, and not needed to evaluate). Weights, specs, the training
command's arguments and the adapters' base references are kept, so ``python -m rapac_rl.eval --checkpoints DEST`` loads them
and adapters still refuse any other base.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

TRAINED = ("base", "rapac", "rapac-lora", "rapac-target", "a2c2")


def export_checkpoint(source: str | Path, dest: str | Path) -> Path:
    """Writes ``source`` with only the arguments of its ``train`` entry to ``dest`` (atomically); returns ``dest``."""
    from rapac_rl.policies.checkpoint import read_checkpoint, write_checkpoint_data

    data = read_checkpoint(source)
    train = data.pop("train", {})
    if "args" in train:
        data["train"] = {"args": train["args"]}
    return write_checkpoint_data(data, dest)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rapac_rl.export", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--task", required=True, help="e.g. kinetix/cartpole_thrust")
    parser.add_argument("--seeds", default="0", help="comma-separated training seeds (default: 0)")
    parser.add_argument("--source", type=Path, default=Path("checkpoints"), help="default: %(default)s")
    parser.add_argument("--dest", type=Path, default=Path("pretrained"), help="default: %(default)s")
    args = parser.parse_args(argv)
    copied = 0
    for seed in args.seeds.split(","):
        folder = Path(args.task.replace("/", "_")) / f"seed{int(seed)}"
        for trained in TRAINED:
            source = args.source / folder / trained / "final.pt"
            if source.exists():
                dest = export_checkpoint(source, args.dest / folder / trained / "final.pt")
                print(f"{source} -> {dest} ({dest.stat().st_size / 1e6:.2f} MB)")
                copied += 1
    if not copied:
        raise SystemExit(f"no final.pt under {args.source / args.task.replace('/', '_')} for seeds {args.seeds}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
