"""Train a delay-free base policy, RAPAC's compensation pathway, or A2C2's correction head.

    python -m rapac_rl.train base  --task kinetix/cartpole_thrust --demos DEMOS --out runs/base
    python -m rapac_rl.train rapac --task kinetix/cartpole_thrust --demos DEMOS --base runs/base/final.pt \\
        --variant full --out runs/rapac
    python -m rapac_rl.train a2c2  --task kinetix/cartpole_thrust --demos DEMOS --base runs/base/final.pt --out runs/a2c2
    python -m rapac_rl.train base  --task robomimic/can --demos demos/can.hdf5 --out runs/can/base

The base is a flow MLP-Mixer on Kinetix (H = 8, d_max = 4) and a diffusion transformer on
RoboMimic (H = 16, d_max = 7, two observation frames, EMA weights); ``--policy``,
``--horizon``, ``--max-delay`` and ``--ema`` override the task's defaults. ``--demos`` is a
demonstrations folder (``python -m rapac_rl.demos``) or a robomimic-layout HDF5 file.

Each run writes ``OUT/latest.pt`` every ``--save-every`` steps, every ``--save-minutes``
minutes and on Ctrl-C, and ``OUT/final.pt`` at the end (all :mod:`rapac_rl.policies.checkpoint` files, with the optimizer and RNG states; with
EMA the checkpoint's weights are the averages), and logs the loss with a torchrl logger
(CSV under ``OUT/<kind>/`` by default). Run the same command again to resume from
``OUT/latest.pt``; a larger ``--steps`` trains further. A resumed run continues its CSV log
from the checkpoint's step (values logged after it are dropped, since those steps run again);
a run that starts afresh starts a fresh log.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import shlex
import signal
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from rapac_rl.arguments import ArgumentParser, non_negative_float, non_negative_int, positive_int

KINDS = ("base", "rapac", "a2c2")

#: Per task family: the base policy, chunk length H, d_max, whether the weights are averaged
#: (EMA) and the optimizer recipe. RoboMimic's is Diffusion Policy's for its transformer
#: (AdamW 1e-4, weight decay 1e-3, linear warm-up then cosine decay); Kinetix keeps a
#: constant 3e-4.
TASK_DEFAULTS = {
    "kinetix": {"policy": "flow", "horizon": 8, "max_delay": 4, "ema": False,
                "lr": 3e-4, "weight_decay": 1e-4, "warmup_steps": 0, "lr_schedule": "constant"},
    "robomimic": {"policy": "dit", "horizon": 16, "max_delay": 7, "ema": True,
                  "lr": 1e-4, "weight_decay": 1e-3, "warmup_steps": 500, "lr_schedule": "cosine"},
}


def data_args(kind: str) -> dict:
    """The arguments that choose ``kind``'s training data, with the values of runs saved before
    they existed: a resumed run must keep them."""
    return {"action_key": "action", "episodes": None} | ({"noise_scale": 1.0} if kind == "a2c2" else {})


def task_defaults(task: str) -> dict:
    """The defaults of ``task``'s family (Kinetix's for families without their own)."""
    return TASK_DEFAULTS.get(task.partition("/")[0], TASK_DEFAULTS["kinetix"])


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="python -m rapac_rl.train", description=__doc__.split("\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n", 2)[2])
    parser.add_argument("kind", choices=KINDS, help="what to train")
    parser.add_argument("--task", required=True, help="env name, e.g. kinetix/cartpole_thrust")
    parser.add_argument("--demos", required=True,
                        help="demonstration folder (python -m rapac_rl.demos) or robomimic-layout HDF5 file")
    parser.add_argument("--action-key", default="action", choices=("action", "planned_action"),
                        help="the demonstrations' actions to clone: action (executed, after the recording's "
                        "action noise and clipping) or planned_action (Kinetix: the expert's, before the noise); "
                        "default: action")
    parser.add_argument("--episodes", type=int,
                        help="train on the first N demonstration episodes only (a data-size ablation); default: all")
    parser.add_argument("--noise-scale", type=float,
                        help="a2c2: scale of the base's initial noise in the chunks the head learns to correct; "
                        "train at the scale it will be evaluated at (default: the task's, as python -m "
                        "rapac_rl.eval uses: 0 on Kinetix, 1 on RoboMimic)")
    parser.add_argument("--filter-key", help="HDF5 demos: train on mask/<key> only (e.g. train); default: all demos")
    parser.add_argument("--out", required=True, help="output folder (checkpoints, logs)")
    parser.add_argument("--base", help="base checkpoint (rapac, a2c2)")
    parser.add_argument("--variant", default="full", choices=("lora", "target", "full"),
                        help="rapac: the Table I variant (default: full)")
    parser.add_argument("--policy", choices=("flow", "dit"),
                        help="base: flow MLP-Mixer or diffusion transformer (default: flow on Kinetix, dit on RoboMimic)")
    parser.add_argument("--size", default="cpu", choices=("cpu", "paper"),
                        help="base: model size; 'paper' is RTC's 4 x 256 mixer (about 3M parameters) or Diffusion "
                        "Policy's 8 x 256 transformer with 100 DDPM steps (cpu: 4 x 128, 10 DDIM steps)")
    parser.add_argument("--horizon", type=int, help="base: chunk length H (default: 8 on Kinetix, 16 on RoboMimic)")
    parser.add_argument("--max-delay", type=int, help="rapac: d_max (default: 4 on Kinetix, 7 on RoboMimic)")
    parser.add_argument("--ema", action=argparse.BooleanOptionalAction,
                        help="keep an EMA of the trained weights and save it (default: on for RoboMimic)")
    parser.add_argument("--steps", type=int, default=10_000, help="optimizer steps in all (default: 10000)")
    parser.add_argument("--batch-size", type=int, default=256, help="default: 256")
    parser.add_argument("--lr", type=float, help="AdamW peak learning rate (default: 3e-4 on Kinetix, 1e-4 on RoboMimic)")
    parser.add_argument("--weight-decay", type=float, help="AdamW weight decay (default: 1e-4 on Kinetix, 1e-3 on RoboMimic)")
    parser.add_argument("--warmup-steps", type=int,
                        help="steps of linear learning-rate warm-up from 0 (default: 0 on Kinetix, 500 on RoboMimic)")
    parser.add_argument("--lr-schedule", choices=("constant", "cosine"),
                        help="after the warm-up: constant, or cosine decay to 0 at --steps "
                        "(default: constant on Kinetix, cosine on RoboMimic)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="seed of the initialisation and the sampled batches, >= 0 (default: 0)")
    parser.add_argument("--save-every", type=positive_int, default=1000,
                        help="steps between checkpoints (default: 1000)")
    parser.add_argument("--save-minutes", type=non_negative_float, default=1.0,
                        help="also write OUT/latest.pt when this many minutes passed since the last one "
                        "(default: 1; it is written on Ctrl-C too)")
    parser.add_argument("--log-every", type=int, default=50, help="steps between logged losses (default: 50)")
    parser.add_argument("--logger", default="csv", choices=("csv", "tensorboard", "wandb", "mlflow"),
                        help="torchrl logger backend (default: csv)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default: 1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def learning_rate(step: int, peak: float, warmup: int, total: int, schedule: str) -> float:
    """The learning rate of optimizer step ``step`` (0-based): linear warm-up, then constant or cosine to 0."""
    if step < warmup:
        return peak * (step + 1) / warmup
    if schedule == "cosine":
        progress = (step - warmup) / max(1, total - warmup)
        return peak * 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))
    return peak


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    for name, value in task_defaults(args.task).items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    if args.kind != "base" and args.base is None:
        print(f"error: {args.kind} training needs --base (a base checkpoint)", file=sys.stderr)
        return 2
    if args.noise_scale is not None and args.kind != "a2c2":
        print(f"error: --noise-scale applies to a2c2 training (the base chunks its head corrects); "
              f"{args.kind} training samples no chunks", file=sys.stderr)
        return 2
    if args.kind == "a2c2":
        from rapac_rl.methods import default_noise_scale
        from rapac_rl.policies.generator_actor import check_noise_scale

        try:
            args.noise_scale = check_noise_scale(default_noise_scale(args.task) if args.noise_scale is None
                                                 else args.noise_scale)
        except ValueError as error:
            print(f"error: --noise-scale: {error}", file=sys.stderr)
            return 2
    try:
        run(args)
    except Interrupted as stop:
        print(f"\ninterrupted at step {stop.step} of {args.steps}: saved {stop.path}; resume with: "
              f"{shlex.join(['python', '-m', 'rapac_rl.train', *argv])}", file=sys.stderr)
        return 130
    return 0


class Interrupted(Exception):
    """Ctrl-C during training, after the state at ``step`` was saved to ``path``."""

    def __init__(self, step: int, path: Path):
        super().__init__(step, path)
        self.step, self.path = step, path


class Job:
    """What one kind of training needs: the trained module, its batches, loss and checkpoint payload."""

    def __init__(self, module, params, buffer, loss, spec: dict, state, base: str | None = None):
        self.module, self.params, self.buffer, self.loss = module, params, buffer, loss
        self.spec, self.state, self.base = spec, state, base


def base_job(args, demos, generator) -> Job:
    from rapac_rl.data.samples import sample_buffer
    from rapac_rl.policies import DiffusionPolicy, FlowMixerConfig, FlowPolicy

    dims = {"obs_dim": demos["observation"].shape[-1], "action_dim": demos["action"].shape[-1],
            "horizon": args.horizon}
    if args.policy == "dit":
        policy = DiffusionPolicy.named(args.size, **dims)
        s = policy.schedule
        name = f"diffusion transformer '{args.size}' ({s.sampler.upper()}, {s.inference_steps} steps)"
    else:
        policy, name = FlowPolicy(FlowMixerConfig.named(args.size, **dims)), f"flow mixer '{args.size}'"
    policy.fit_normalizers(demos["observation"], demos["action"])
    buffer = sample_buffer(demos, policy.config.horizon, 0, args.batch_size, policy.obs_norm, policy.action_norm,
                           generator, obs_horizon=policy.obs_horizon)
    print(f"base: {name}, {sum(p.numel() for p in policy.parameters()):,} parameters")
    return Job(policy, list(policy.parameters()), buffer,
               lambda batch: policy.loss(batch["observation"], batch["target", "actions"], generator=generator),
               policy.spec(), policy.state_dict)


def rapac_job(args, demos, generator) -> Job:
    from rapac_rl.data.samples import sample_buffer
    from rapac_rl.policies import RAPACActor, RAPACConfig, load_policy

    policy = load_policy(args.base, task=args.task)
    actor = RAPACActor(policy, RAPACConfig(variant=args.variant, max_delay=args.max_delay))
    report = actor.parameter_report()
    print(f"rapac '{args.variant}': trainable {report['trainable']:,} parameters "
          f"(LoRA {report['lora']:,} + encoder {report['encoder']:,}) = {report['trainable_share']:.2%} "
          f"of the frozen base's {report['base']:,} (LoRA alone {report['lora_share']:.2%})")
    buffer = sample_buffer(demos, policy.config.horizon, actor.config.train_max_delay, args.batch_size,
                           policy.obs_norm, policy.action_norm, generator, obs_horizon=policy.obs_horizon)
    return Job(actor, actor.trainable_parameters(), buffer, lambda batch: actor.loss(batch, generator),
               actor.config.to_dict(), actor.pathway_state_dict, base=args.base)


def a2c2_job(args, demos, generator) -> Job:
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    from rapac_rl.baselines import A2C2Actor, A2C2Config, A2C2Head, a2c2_samples
    from rapac_rl.policies import load_policy

    policy = load_policy(args.base, task=args.task)
    c = policy.config
    actor = A2C2Actor(policy, A2C2Head(A2C2Config(obs_dim=c.obs_dim, action_dim=c.action_dim, horizon=c.horizon)))
    samples = a2c2_samples(demos, policy, generator, noise_scale=args.noise_scale)
    buffer = ReplayBuffer(storage=LazyTensorStorage(samples.shape[0]), batch_size=args.batch_size, generator=generator)
    buffer.extend(samples)
    print(f"a2c2: head of {sum(p.numel() for p in actor.head.parameters()):,} parameters, "
          f"{samples.shape[0]:,} per-step samples from base chunks (noise scale {args.noise_scale}) on the demos")
    return Job(actor.head, list(actor.head.parameters()), buffer, actor.loss,
               actor.head.config.to_dict(), actor.head.state_dict, base=args.base)


def run(args) -> None:
    """Trains (or resumes) the job ``args`` describes."""
    import torch
    from torchrl.record.loggers import get_logger

    from rapac_rl.progress import progress_bar

    from rapac_rl.data.task_demos import first_episodes, load_task_demos, with_actions
    from rapac_rl.policies.checkpoint import read_checkpoint, save_checkpoint
    from rapac_rl.policies.ema import EMA

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    generator = torch.Generator().manual_seed(args.seed)
    demos, demos_task = load_task_demos(args.demos, args.filter_key)
    if (demos_task or args.task) != args.task:
        raise SystemExit(f"error: --demos {args.demos} holds demonstrations of {demos_task!r}, "
                         f"not of --task {args.task!r}")
    try:
        demos = with_actions(demos, args.action_key)
        if args.episodes is not None:
            demos = first_episodes(demos, args.episodes)
    except ValueError as error:
        raise SystemExit(f"error: --demos {args.demos}: {error}") from None
    job = {"base": base_job, "rapac": rapac_job, "a2c2": a2c2_job}[args.kind](args, demos, generator)
    optimizer = torch.optim.AdamW(job.params, lr=args.lr, weight_decay=args.weight_decay)
    ema = EMA(job.params) if args.ema else None
    out = Path(args.out)
    latest, start = out / "latest.pt", 0
    if latest.exists():
        saved = read_checkpoint(latest, kind=args.kind, task=args.task)
        if saved["spec"] != job.spec:
            raise SystemExit(f"error: {latest} was trained with {saved['spec']}, not {job.spec}; "
                             "use another --out to start afresh")
        if ("ema" in saved["train"]) != (ema is not None):
            raise SystemExit(f"error: {latest} was trained {'with' if 'ema' in saved['train'] else 'without'} --ema; "
                             "resume it the same way or use another --out")
        saved_args = saved["train"].get("args", {})
        for name, default in data_args(args.kind).items():
            if saved_args.get(name, default) != getattr(args, name):
                flag = "--" + name.replace("_", "-")
                raise SystemExit(f"error: {latest} was trained with {flag} {saved_args.get(name, default)}, "
                                 f"not {getattr(args, name)}; resume it the same way or use another --out")
        load_state(job, saved["state"])
        if ema is not None:  # the checkpoint's weights are the averages; the trained ones are kept beside them
            ema.load_state_dict(saved["train"]["ema"])
            with torch.no_grad():
                for param, trained in zip(job.params, saved["train"]["trained"], strict=True):
                    param.copy_(trained)
        optimizer.load_state_dict(saved["train"]["optimizer"])
        generator.set_state(saved["train"]["generator"])
        torch.set_rng_state(saved["train"]["torch_rng"])
        start = saved["train"]["step"]
        print(f"resuming from {latest} at step {start}")

    def save(path: Path, step: int) -> None:
        train = {"step": step, "optimizer": optimizer.state_dict(), "generator": generator.get_state(),
                 "torch_rng": torch.get_rng_state(), "args": vars(args)}
        if ema is not None:
            train.update(ema=ema.state_dict(), trained=[p.detach().clone() for p in job.params])
        with ema.applied() if ema is not None else contextlib.nullcontext():
            save_checkpoint(path, kind=args.kind, task=args.task, spec=job.spec, state=job.state(),
                            base=job.base, train=train)

    if args.logger == "csv":
        trim_csv_log(out / args.kind, start)
    logger = get_logger(args.logger, logger_name=str(out), experiment_name=args.kind)
    logger.log_hparams({k: v for k, v in vars(args).items() if v is not None})
    job.module.train()

    def train_step(step: int) -> None:
        for group in optimizer.param_groups:
            group["lr"] = learning_rate(step, args.lr, args.warmup_steps, args.steps, args.lr_schedule)
        loss = job.loss(job.buffer.sample())
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if ema is not None:
            ema.update()
        if (step + 1) % args.log_every == 0 or step + 1 == args.steps:
            logger.log_scalar("loss", loss.item(), step=step + 1)
            logger.log_scalar("lr", optimizer.param_groups[0]["lr"], step=step + 1)
            bar.set_postfix(loss=f"{loss.item():.4f}")

    bar = progress_bar(args.steps, f"train {args.kind}", initial=start, disable=args.no_progress)
    saved_at = time.monotonic()
    with finishing_the_step_on_ctrl_c() as stop:
        for step in range(start, args.steps):
            train_step(step)
            bar.update(1)
            done = step + 1
            if stop.requested:
                bar.close()
                save(latest, done)
                raise Interrupted(done, latest)
            if done < args.steps and (done % args.save_every == 0
                                      or time.monotonic() - saved_at >= 60 * args.save_minutes):
                save(latest, done)
                saved_at = time.monotonic()
    bar.close()
    save(latest, max(start, args.steps))
    save(out / "final.pt", max(start, args.steps))
    print(f"wrote {out / 'final.pt'}")


class _StopRequest:
    requested = False


@contextlib.contextmanager
def finishing_the_step_on_ctrl_c() -> Iterator[_StopRequest]:
    """Within the block, a first Ctrl-C only sets ``requested`` (so the running step finishes and its
    state can be saved whole); a second one interrupts at once."""
    stop = _StopRequest()

    def request(signum, frame):
        if stop.requested:
            raise KeyboardInterrupt
        stop.requested = True

    previous = signal.signal(signal.SIGINT, request)
    try:
        yield stop
    finally:
        signal.signal(signal.SIGINT, previous)


def trim_csv_log(folder: Path, last_step: int) -> None:
    """Keeps the values a CSV logger logged in ``folder`` up to ``last_step``, the step a run resumes from.

    The steps after it run again and log again; at 0 (a fresh start) the log starts empty.
    """
    from rapac_rl.atomic_files import atomic_write

    for path in (folder / "scalars").glob("*.csv"):
        kept = [line for line in path.read_text().splitlines() if line and float(line.split(",")[0]) <= last_step]
        with atomic_write(path) as tmp:
            tmp.write_text("".join(line + "\n" for line in kept))


def load_state(job: Job, state: dict) -> None:
    """Restores the trained weights of a job from a checkpoint's ``state``."""
    if hasattr(job.module, "load_pathway_state_dict"):
        job.module.load_pathway_state_dict(state)
    else:
        job.module.load_state_dict(state)


if __name__ == "__main__":
    sys.exit(main())
