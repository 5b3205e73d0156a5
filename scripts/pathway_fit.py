"""How close each method's executed actions are to the expert's, offline, at every delay.

    python scripts/pathway_fit.py --demos data/robomimic/can.hdf5 --checkpoints pretrained/robomimic_can/seed0 \\
        --methods rapac,rapac-lora,rapac-target --samples 2048

On windows of the demonstrations built as the pathways' training samples are
(:mod:`rapac_rl.data.samples`: observation ``o_t``, pending ``a_t .. a_{t+d-1}``, ``d`` uniform
in ``0..d_max``), every method samples a chunk from the same initial noise, and the K actions
it would execute from the response on are compared with the expert's ``a_{t+d} .. a_{t+d+K-1}``:
entries ``d .. d+K-1`` of a request-aligned chunk (the base, i.e. Naive, and ``rapac-lora``),
entries ``0 .. K-1`` of a response-aligned one (``rapac``, ``rapac-target``, ``rapac-delay``).
Prints, per delay, the mean squared error in the base's normalized action units over those
K actions, and over the first of them alone (the switch from the pending actions to the new
chunk), with its standard error over windows. ``--out`` also writes the numbers as JSON.

This separates what a pathway learned from what the closed loop does with it: a method
whose offline error is below the base's at d >= 1 predicts the response-aligned actions
better than the shifted base chunk does.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from tensordict import TensorDict

from rapac_rl.atomic_files import atomic_write
from rapac_rl.data.samples import sample_buffer
from rapac_rl.data.task_demos import load_task_demos
from rapac_rl.methods import load_actor
from rapac_rl.profiles import profile


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python scripts/pathway_fit.py", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("--demos", required=True, help="the demonstrations the checkpoints were trained on")
    parser.add_argument("--checkpoints", required=True, type=Path,
                        help="a seed folder: <method>/final.pt beside base/final.pt")
    parser.add_argument("--methods", default="rapac", help="comma-separated trained methods (default: %(default)s)")
    parser.add_argument("--samples", type=int, default=2048, help="windows, >= 1 (default: %(default)s)")
    parser.add_argument("--noise-scale", type=float, default=None,
                        help="scale of the initial noise (default: the task family's)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the windows, delays and noise (default: %(default)s)")
    parser.add_argument("--batch", type=int, default=512, help="windows per sampling call (default: %(default)s)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=None, help="also write the numbers to this JSON file")
    return parser


def executed(chunk: torch.Tensor, delay: torch.Tensor, execute: int, alignment: str) -> torch.Tensor:
    """The ``execute`` entries of ``chunk`` ``[B, H, A]`` the executor runs from the response on."""
    start = delay if alignment == "request" else torch.zeros_like(delay)
    index = start.unsqueeze(-1) + torch.arange(execute)
    return chunk.gather(1, index.unsqueeze(-1).expand(*index.shape, chunk.shape[-1]))


def squared_errors(actor, batch: TensorDict, noise: torch.Tensor, execute: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Per window: the mean squared error over the executed actions, and of the first one."""
    delay = batch["pending", "delay"].squeeze(-1)
    norm = actor.policy.action_norm
    td = TensorDict(pending={"actions": norm.denormalize(batch["pending", "actions"]), "mask": batch["pending", "mask"]},
                    batch_size=batch.batch_size)
    with torch.no_grad():
        chunk = actor.generate(batch["observation"], noise, td)
    error = (executed(chunk, delay, execute, actor.alignment) - batch["target", "actions"][:, :execute]) ** 2
    valid = (~batch["target", "is_pad"][:, :execute]).float()
    per_window = (error.mean(-1) * valid).sum(-1) / valid.sum(-1).clamp(min=1)
    return per_window, error[:, 0].mean(-1)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.samples < 1 or args.batch < 1:
        raise SystemExit(f"error: --samples and --batch must be >= 1, got {args.samples} and {args.batch}")
    torch.set_num_threads(args.threads)
    methods = [m for m in args.methods.split(",") if m]
    paths = {"naive": args.checkpoints / "base" / "final.pt"} | {m: args.checkpoints / m / "final.pt" for m in methods}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        raise SystemExit(f"error: no checkpoint at {', '.join(missing)}")
    demos, task = load_task_demos(args.demos)
    tasks = profile(task)
    scale = tasks.noise_scale if args.noise_scale is None else args.noise_scale
    actors = {m: load_actor(p, task=task, noise_scale=scale) for m, p in paths.items()}
    online = [m for m, actor in actors.items() if hasattr(actor, "correction")]
    if online:
        raise SystemExit(f"error: --methods {','.join(online)}: corrects every step from that step's observation, "
                         "so its chunk offline is the base's; only chunk methods are compared here")
    base = actors["naive"].policy
    generator = torch.Generator().manual_seed(args.seed)
    buffer = sample_buffer(demos, base.config.horizon, tasks.max_delay, args.batch, base.obs_norm, base.action_norm,
                           generator, obs_horizon=base.obs_horizon)
    errors = {m: ([], []) for m in actors}
    delays = []
    for start in range(0, args.samples, args.batch):
        batch = buffer.sample()[: min(args.batch, args.samples - start)]
        noise = scale * torch.randn(batch["target", "actions"].shape, generator=generator)
        delays.append(batch["pending", "delay"].squeeze(-1))
        for method, actor in actors.items():
            for kept, new in zip(errors[method], squared_errors(actor, batch, noise, tasks.execute)):
                kept.append(new)
        print(f"{start + batch.shape[0]}/{args.samples} windows", flush=True)
    delay = torch.cat(delays)
    table = {}
    for method, (window, first) in errors.items():
        window, first = torch.cat(window), torch.cat(first)
        table[method] = {}
        for d in range(tasks.max_delay + 1):
            at = delay == d
            n = int(at.sum())
            table[method][d] = {"windows": n, "mse": window[at].mean().item(), "mse_se": (window[at].std() / n ** 0.5).item(),
                                "first_mse": first[at].mean().item(), "first_se": (first[at].std() / n ** 0.5).item()}
    print(f"{task}, noise scale {scale}, {args.samples} windows: mean squared error over the {tasks.execute} "
          "executed actions [standard error]; in brackets after it, that of the first executed action")
    print("method        " + "".join(f"{f'd={d}':>24}" for d in range(tasks.max_delay + 1)))
    for method, rows in table.items():
        print(f"{method:<14}" + "".join(f"{r['mse']:>8.4f} [{r['mse_se']:.4f}] ({r['first_mse']:.3f})" for r in rows.values()))
    if args.out is not None:
        record = {"task": task, "noise_scale": scale, "samples": args.samples, "seed": args.seed,
                  "checkpoints": {m: str(p) for m, p in paths.items()}, "execute": tasks.execute, "table": table}
        with atomic_write(args.out) as tmp:
            tmp.write_text(json.dumps(record, indent=1))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
