"""How large A2C2's learned correction is, per action dimension, on the demonstrations' states.

    python scripts/a2c2_residuals.py checkpoints/kinetix_h17_unicycle/seed0/a2c2/final.pt \\
        --demos data/demos/h17_unicycle --episodes 40

prints, in the base policy's normalized action units, the spread of the base's chunk entries,
of the training target (expert action minus base action) and of the head's residual, and
the head's mean squared error against the target next to that of a zero residual; then the
same for action dimension ``--dim`` per chunk index k.
``--scaled-head DIR`` also writes a copy of the checkpoint set (base, and the A2C2 head with
its last layer multiplied by ``--head-scale``, default 0) under ``DIR/<task>/seed<S>/``, for
``python -m rapac_rl.eval --methods a2c2,naive --checkpoints DIR``: a zero correction must give
Naive's cells, and smaller scales show how success depends on the correction's gain.
"""

from __future__ import annotations

import argparse
import re
import shutil
from pathlib import Path

import torch

from rapac_rl.atomic_files import atomic_write
from rapac_rl.baselines.a2c2 import a2c2_samples
from rapac_rl.data import load_demos
from rapac_rl.methods import load_actor
from rapac_rl.policies.checkpoint import CheckpointError, read_checkpoint, resolve_base, write_checkpoint_data


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", type=Path, help="an A2C2 final.pt written by rapac_rl.train a2c2")
    parser.add_argument("--demos", type=Path, required=True, help="the demonstration folder it was trained on")
    parser.add_argument("--episodes", type=int, default=40, help="first N episodes to measure on (default 40)")
    parser.add_argument("--noise-scale", type=float, default=0.0, help="base sampling noise scale (default 0)")
    parser.add_argument("--dim", type=int, default=0, help="action dimension of the per-index table (default 0)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scaled-head", type=Path, metavar="DIR", help="also write the scaled-head checkpoint set here")
    parser.add_argument("--head-scale", type=float, default=0.0, help="factor on the head's last layer (default 0)")
    args = parser.parse_args()

    try:
        data = read_checkpoint(args.checkpoint, kind="a2c2")
    except CheckpointError as error:
        parser.error(str(error))
    seed_folder = args.checkpoint.resolve().parent.parent.name
    if args.scaled_head and not re.fullmatch(r"seed\d+", seed_folder):
        parser.error(f"--scaled-head needs the checkpoint in a <task>/seed<S>/a2c2/ folder, "
                     f"got {args.checkpoint} (its seed folder is {seed_folder!r})")
    actor = load_actor(args.checkpoint)
    if not 0 <= args.dim < actor.head.config.action_dim:
        parser.error(f"--dim {args.dim} is not an action dimension (0..{actor.head.config.action_dim - 1})")
    demos, _ = load_demos(args.demos)
    demos = demos[torch.isin(demos["episode"], demos["episode"].unique()[: args.episodes])]
    samples = a2c2_samples(demos, actor.policy, torch.Generator().manual_seed(args.seed), noise_scale=args.noise_scale)
    with torch.no_grad():
        residual = actor.head(samples["observation"], samples["base_action"], samples["index"])
    target = samples["target"]
    print(f"{samples.shape[0]} per-step samples from {demos['episode'].unique().numel()} episodes, "
          "normalized action units")
    for name, value in [("base action std", samples["base_action"].std(0)), ("target mean", target.mean(0)),
                        ("target std", target.std(0)), ("residual mean", residual.mean(0)),
                        ("residual std", residual.std(0))]:
        print(f"{name:>16}: " + " ".join(f"{v:+.3f}" for v in value.tolist()))
    print(f"MSE head {((residual - target) ** 2).mean():.4f}, zero residual {(target ** 2).mean():.4f}")
    index = samples["index"].squeeze(-1)
    print(f"action dimension {args.dim} per chunk index k:")
    for k in index.unique().tolist():
        t, r = target[index == k, args.dim], residual[index == k, args.dim]
        print(f"  k={k}: target std {t.std():.3f}, residual std {r.std():.3f}, "
              f"MSE head {((r - t) ** 2).mean():.3f}, zero residual {(t ** 2).mean():.3f}")

    if args.scaled_head:
        last = f"mlp.{len(actor.head.mlp) - 1}"
        for name in (f"{last}.weight", f"{last}.bias"):
            data["state"][name] = data["state"][name] * args.head_scale
        dest = args.scaled_head / data["task"].replace("/", "_") / seed_folder
        base, _ = resolve_base(args.checkpoint, data)
        with atomic_write(dest / "base" / "final.pt") as tmp:  # where the head's recorded relpath looks
            shutil.copyfile(base, tmp)
        print(f"wrote {write_checkpoint_data(data, dest / 'a2c2' / 'final.pt')}")


if __name__ == "__main__":
    main()
