"""``python -m rapac_rl.export``: copy trained checkpoints without their training state.

    python -m rapac_rl.export --task kinetix/cartpole_thrust --seeds 0 --source checkpoints --dest pretrained

copies ``SOURCE/<task>/seed<s>/<folder>/final.pt`` to the same place under ``DEST`` for
every training found (the base, and each method that trains its own checkpoint), dropping
the optimizer and RNG state (a third of the size of a final checkpoint, and not needed to
evaluate). Weights, specs, the training's resolved configuration, the base a ``--init``
run started from and the adapters' base references are kept, so ``python -m rapac_rl.eval
--checkpoints DEST`` loads them and adapters still refuse any other base.

``--half`` stores the weight matrices in float16 (half the bytes; they load back into
float32 modules), and the small tensors (biases, normalizer statistics) as they are. A base
exported so is another base, with its own content hash: its cells are its own, and a
pathway to run on it must be trained on it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rapac_rl.arguments import ArgumentParser, fail, int_list, one_line_errors


HALF_MIN_ELEMENTS = 1024
"""``--half`` stores float32 tensors of at least this many elements in float16: the weight
matrices, where the bytes are; smaller ones keep their precision."""


def export_checkpoint(source: str | Path, dest: str | Path, half: bool = False) -> Path:
    """Writes ``source`` with only the arguments of its ``train`` entry to ``dest`` (atomically); returns ``dest``.

    ``half``: the weight matrices in float16 (a base's content hash is then that of its new weights).
    """
    import torch

    from rapac_rl.policies.checkpoint import content_hash, read_checkpoint, write_checkpoint_data

    data = read_checkpoint(source)
    train = data.pop("train", {})
    kept = {key: train[key] for key in ("args", "init") if key in train}
    if kept:
        data["train"] = kept
    if half:
        data["state"] = {name: t.half() if t.dtype == torch.float32 and t.numel() >= HALF_MIN_ELEMENTS else t
                         for name, t in data["state"].items()}
        if data["kind"] == "base":
            data["hash"] = content_hash(data["spec"], data["state"])
    return write_checkpoint_data(data, dest)


def main(argv: list[str] | None = None) -> int:
    from rapac_rl.methods import trainings

    parser = ArgumentParser(prog="python -m rapac_rl.export", description=__doc__.split("\n\n")[0],
                            formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--task", required=True, help="e.g. kinetix/cartpole_thrust")
    parser.add_argument("--seeds", type=int_list, default=[0], help="training seeds, e.g. 0,1,2 or 0-2 (default: 0)")
    parser.add_argument("--source", type=Path, default=Path("checkpoints"), help="default: %(default)s")
    parser.add_argument("--dest", type=Path, default=Path("pretrained"), help="default: %(default)s")
    parser.add_argument("--half", action="store_true", help="store the weight matrices in float16 (half the size)")
    args = parser.parse_args(argv)
    copied = 0
    for seed in args.seeds:
        folder = Path(args.task.replace("/", "_")) / f"seed{seed}"
        for trained in trainings():
            source = args.source / folder / trained / "final.pt"
            if source.exists():
                with one_line_errors():
                    dest = export_checkpoint(source, args.dest / folder / trained / "final.pt", half=args.half)
                print(f"{source} -> {dest} ({dest.stat().st_size / 1e6:.2f} MB)")
                copied += 1
    if not copied:
        raise fail(f"no final.pt under {args.source / args.task.replace('/', '_')} for seeds "
                   f"{','.join(map(str, args.seeds))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
