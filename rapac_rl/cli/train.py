"""Train a delay-free base policy, or a method's own checkpoint on a frozen base.

    python -m rapac_rl.train base  --task kinetix/cartpole_thrust --demos DEMOS --out runs/base
    python -m rapac_rl.train rapac --task kinetix/cartpole_thrust --demos DEMOS --base runs/base/final.pt --out runs/rapac
    python -m rapac_rl.train rapac-lora --task kinetix/cartpole_thrust --demos DEMOS --base runs/base/final.pt \\
        --out runs/rapac-lora
    python -m rapac_rl.train a2c2  --task kinetix/cartpole_thrust --demos DEMOS --base runs/base/final.pt --out runs/a2c2
    python -m rapac_rl.train base  --task robomimic/can --demos demos/can.hdf5 --out runs/can/base

What to train is ``base`` or a method that trains its own checkpoint (python -m
rapac_rl.eval --list-methods); ``rapac --variant lora`` is ``rapac-lora``. The base is a
flow MLP-Mixer on Kinetix and a diffusion transformer on RoboMimic (two observation frames,
EMA weights). Every setting left out takes the task family's value (below, from
rapac_rl/profiles.py). ``--demos`` is a demonstrations folder (``python -m rapac_rl.demos``)
or a robomimic-layout HDF5 file.

``--init`` continues a base from weights alone (an exported checkpoint keeps no optimizer
state): the run starts from those weights with a fresh optimizer and schedule, and its
checkpoints name the initial base by content hash (``train.init``, kept by the export).

Each run writes ``OUT/latest.pt`` every ``--save-every`` steps, every ``--save-minutes``
minutes and on Ctrl-C, and ``OUT/final.pt`` at the end (all :mod:`rapac_rl.policies.checkpoint`
files, with the optimizer and RNG states and, under ``train.args``, the run's resolved
configuration; with EMA the checkpoint's weights are the averages), and logs the loss with a
torchrl logger (CSV under ``OUT/<kind>/`` by default). Run the same command again to resume
from ``OUT/latest.pt``; a larger ``--steps`` trains further. A resumed run continues its CSV
log from the checkpoint's step (values logged after it are dropped, since those steps run
again); a run that starts afresh starts a fresh log.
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
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from rapac_rl.arguments import ArgumentParser, non_negative_float, non_negative_int, one_line_errors, positive_int
from rapac_rl.profiles import Recipe

PROG = "python -m rapac_rl.train"


@dataclass(frozen=True)
class TrainConfig(Recipe):
    """The resolved configuration of one training run, as its checkpoints store it (``train.args``):
    the optimiser :class:`~rapac_rl.profiles.Recipe` and what the run trains, on what, and how it logs.

    :func:`resolve_config` fills every setting the command line leaves out from the task
    family's :class:`~rapac_rl.profiles.TaskProfile`.

    Examples:
        >>> config = resolve_config(build_parser().parse_args(
        ...     ["rapac", "--variant", "lora", "--task", "robomimic/can", "--demos", "d", "--out", "o", "--base", "b"]))
        >>> config.method, config.variant, config.max_delay, config.steps, config.lr, config.ema
        ('rapac-lora', 'lora', 7, 4000, 0.0005, True)
    """

    method: str
    """What is trained: ``base`` or a method's own checkpoint (``rapac``, ``rapac-lora``, ``a2c2``, ...)."""
    task: str
    demos: str
    out: str
    base: str | None
    init: str | None
    """Base: the base checkpoint whose weights the run starts from (its optimizer and schedule start afresh)."""
    action_key: str
    episodes: int | None
    successful_only: bool
    """Train on the episodes that end in success only."""
    filter_key: str | None
    noise_scale: float | None
    """A2C2: the scale of the base's initial noise in the chunks its head learns to correct."""
    variant: str | None
    """RAPAC: the variant its training fixes."""
    policy: str
    size: str
    quaternion_features: bool | None
    """Base: encode the observation's quaternions sign-free (RoboMimic's layout says where they are)."""
    horizon: int
    max_delay: int
    min_delay: int | None
    """RAPAC: the smallest delay of its training samples, drawn uniformly in ``min_delay..max_delay``."""
    seed: int
    save_every: int
    save_minutes: float
    log_every: int
    logger: str
    threads: int
    no_progress: bool


def family_defaults() -> str:
    """The settings each task family gives a run that leaves them out, as flags (for ``--help``)."""
    from rapac_rl.profiles import PROFILES

    def recipe(r) -> str:
        return (f"--steps {r.steps} --batch-size {r.batch_size} --lr {r.lr:g} --weight-decay {r.weight_decay:g} "
                f"--warmup-steps {r.warmup_steps} --lr-schedule {r.lr_schedule} {'--ema' if r.ema else '--no-ema'}")

    lines = ["defaults per task family (rapac_rl/profiles.py; a flag overrides one):"]
    for p in PROFILES.values():
        if p.demos is not None:
            lines += [f"  {p.family}: --policy {p.base_policy} --horizon {p.horizon} --max-delay {p.max_delay} "
                      f"--noise-scale {p.noise_scale:g} (a2c2)",
                      f"    base:     {recipe(p.base)}", f"    pathways: {recipe(p.pathway)}"]
            lines += [f"    base of {task}: --steps {steps}" for task, steps in p.base_steps]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    from rapac_rl.methods import trainings

    doc = __doc__.split("\n", 2)
    parser = ArgumentParser(prog=PROG, description=doc[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                            epilog=doc[2] + "\n" + family_defaults())
    names = list(trainings())
    parser.add_argument("method", choices=names, metavar="METHOD",
                        help=f"what to train: {', '.join(names)}")
    parser.add_argument("--task", required=True, help="env name, e.g. kinetix/cartpole_thrust")
    parser.add_argument("--demos", required=True,
                        help="demonstration folder (python -m rapac_rl.demos) or robomimic-layout HDF5 file; several joined "
                        "by commas train on all of them (e.g. demonstrations and DAgger episodes)")
    parser.add_argument("--action-key", default="action", choices=("action", "planned_action"),
                        help="the demonstrations' actions to clone: action (executed, after the recording's "
                        "action noise and clipping) or planned_action (Kinetix: the expert's, before the noise); "
                        "default: action")
    parser.add_argument("--episodes", type=int,
                        help="train on the first N demonstration episodes only (a data-size ablation); default: all")
    parser.add_argument("--successful-only", action="store_true",
                        help="train on the demonstration episodes that end in success only (after --episodes); "
                        "default: every episode")
    parser.add_argument("--noise-scale", type=float,
                        help="a2c2: scale of the base's initial noise in the chunks the head learns to correct; "
                        "train at the scale it will be evaluated at (default: the task's, as python -m "
                        "rapac_rl.eval uses)")
    parser.add_argument("--filter-key", help="HDF5 demos: train on mask/<key> only (e.g. train); default: all demos")
    parser.add_argument("--out", required=True, help="output folder (checkpoints, logs)")
    parser.add_argument("--base", help="the base checkpoint a method trains on")
    parser.add_argument("--init", help="base: start from this base checkpoint's weights (e.g. a committed export "
                        "under pretrained/, float16 or not; same task, model and size) instead of a fresh "
                        "initialisation: the optimizer, the EMA and the learning-rate schedule start afresh, so "
                        "training continues across sessions from weights alone; a resumed run ignores it "
                        "(OUT/latest.pt holds the weights)")
    parser.add_argument("--variant", choices=("lora", "target", "delay", "full"),
                        help="rapac: the Table I variant (rapac --variant lora is rapac-lora; default: full)")
    parser.add_argument("--policy", choices=("flow", "dit"),
                        help="base: flow MLP-Mixer or diffusion transformer (default: the task family's)")
    parser.add_argument("--size", choices=("cpu", "medium", "paper"),
                        help="base: model size; 'paper' is RTC's 4 x 256 mixer (about 3M parameters) or Diffusion "
                        "Policy's 8 x 256 transformer with 100 DDPM steps (cpu: 4 x 128, 10 DDIM steps); "
                        "'medium' is the 4-block mixer at 128 channels (about 0.76M) or a 6 x 192 transformer with "
                        "10 DDIM steps (about 3.9M); default: the task's "
                        "(python -m rapac_rl.cli.profile TASK base_size)")
    parser.add_argument("--quaternion-features", action=argparse.BooleanOptionalAction,
                        help="base (diffusion transformer on RoboMimic): normalize the observation's quaternions "
                        "as rotation-matrix columns, the same for q and -q (default: the task family's)")
    parser.add_argument("--horizon", type=int, help="base: chunk length H (default: the task family's)")
    parser.add_argument("--max-delay", type=int, help="rapac: d_max (default: the task family's)")
    parser.add_argument("--min-delay", type=non_negative_int,
                        help="rapac (response-aligned variants): the smallest delay its training samples draw, "
                        "uniformly up to --max-delay; a delay-distribution ablation (default: 0)")
    parser.add_argument("--ema", action=argparse.BooleanOptionalAction,
                        help="keep an EMA of the trained weights and save it (default: the task family's)")
    parser.add_argument("--steps", type=int, help="optimizer steps in all (default: the task family's)")
    parser.add_argument("--batch-size", type=int, help="default: the task family's")
    parser.add_argument("--lr", type=float, help="AdamW peak learning rate (default: the task family's)")
    parser.add_argument("--weight-decay", type=float, help="AdamW weight decay (default: the task family's)")
    parser.add_argument("--warmup-steps", type=int,
                        help="steps of linear learning-rate warm-up from 0 (default: the task family's)")
    parser.add_argument("--lr-schedule", choices=("constant", "cosine"),
                        help="after the warm-up: constant, or cosine decay to 0 at --steps (default: the task family's)")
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


def chosen_training(args: argparse.Namespace) -> str:
    """The training ``args`` asks for: the positional name, or with ``--variant`` the training of
    the same checkpoint kind that fixes that variant (``rapac --variant lora`` -> ``rapac-lora``)."""
    from rapac_rl.methods import trainings

    known = trainings()
    chosen = known[args.method]
    if args.variant is None or chosen.fixed.get("variant") == args.variant:
        return args.method
    same_kind = [n for n, t in known.items() if t.kind == chosen.kind]
    picked = [n for n in same_kind if known[n].fixed.get("variant") == args.variant]
    if "variant" not in chosen.fixed or not picked or args.method != same_kind[0]:
        raise ValueError(f"--variant {args.variant} does not apply to {args.method} training"
                         + (f"; train {picked[0]}" if picked else ""))
    return picked[0]


def resolve_config(args: argparse.Namespace) -> TrainConfig:
    """The whole configuration of the run ``args`` asks for, with the task family's defaults filled in.

    Raises ValueError (a usage error) for a flag the chosen training does not read.
    """
    from rapac_rl.methods import trainings
    from rapac_rl.profiles import profile

    name = chosen_training(args)
    training = trainings()[name]
    for option in sorted({o for t in trainings().values() for o in t.options} - set(training.options)):
        if getattr(args, option) is not None:
            readers = [n for n, t in trainings().items() if option in t.options]
            raise ValueError(f"--{option.replace('_', '-')} applies to {', '.join(readers)} "
                             f"training; {name} training does not read it")
    if training.needs_base and args.base is None:
        raise ValueError(f"{name} training needs --base (a base checkpoint)")
    family = profile(args.task)
    recipe = family.pathway if training.needs_base else family.base
    defaults = {"policy": family.base_policy, "size": family.base_size_for(args.task), "horizon": family.horizon,
                "max_delay": family.max_delay, "min_delay": 0 if "min_delay" in training.options else None,
                **{f.name: getattr(recipe, f.name) for f in fields(recipe)},
                "noise_scale": family.noise_scale if "noise_scale" in training.options else None,
                "quaternion_features": family.quaternion_features if "quaternion_features" in training.options else None}
    if not training.needs_base:
        defaults["steps"] = family.base_steps_for(args.task)
    given = {f.name: getattr(args, f.name) for f in fields(TrainConfig) if f.name not in ("method", "variant")}
    resolved = {k: defaults[k] if v is None and k in defaults else v for k, v in given.items()}
    if resolved["min_delay"]:
        if training.fixed.get("variant") == "lora":
            raise ValueError(f"--min-delay {resolved['min_delay']}: {name} trains on request-aligned targets, "
                             "which have no delay")
        if resolved["min_delay"] > resolved["max_delay"]:
            raise ValueError(f"--min-delay {resolved['min_delay']} is above --max-delay {resolved['max_delay']}")
    return TrainConfig(method=name, variant=training.fixed.get("variant"), **resolved)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        config = resolve_config(args)
    except ValueError as error:
        parser.error(str(error))
    if config.noise_scale is not None:
        from rapac_rl.policies.generator_actor import check_noise_scale

        try:
            check_noise_scale(config.noise_scale)
        except ValueError as error:
            parser.error(f"--noise-scale: {error}")
    try:
        with one_line_errors():
            run(config)
    except Interrupted as stop:
        print(f"\ninterrupted at step {stop.step} of {config.steps}: saved {stop.path}; resume with: "
              f"{shlex.join(['python', '-m', 'rapac_rl.train', *argv])}", file=sys.stderr)
        return 130
    return 0


def learning_rate(step: int, peak: float, warmup: int, total: int, schedule: str) -> float:
    """The learning rate of optimizer step ``step`` (0-based): linear warm-up, then constant or cosine to 0."""
    if step < warmup:
        return peak * (step + 1) / warmup
    if schedule == "cosine":
        progress = (step - warmup) / max(1, total - warmup)
        return peak * 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))
    return peak


class Interrupted(Exception):
    """Ctrl-C during training, after the state at ``step`` was saved to ``path``."""

    def __init__(self, step: int, path: Path):
        super().__init__(step, path)
        self.step, self.path = step, path


def run(config: TrainConfig) -> None:
    """Trains (or resumes) the run ``config`` describes."""
    import torch
    from torchrl.record.loggers import get_logger

    from rapac_rl.arguments import fail
    from rapac_rl.data.task_demos import first_episodes, load_task_demos, successful_episodes, with_actions
    from rapac_rl.methods import trainings
    from rapac_rl.policies.checkpoint import read_checkpoint, save_checkpoint
    from rapac_rl.policies.ema import EMA
    from rapac_rl.progress import progress_bar

    training = trainings()[config.method]
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    demos, demos_task = load_task_demos(config.demos, config.filter_key)
    if (demos_task or config.task) != config.task:
        raise fail(f"--demos {config.demos} holds demonstrations of {demos_task!r}, not of --task {config.task!r}")
    try:
        demos = with_actions(demos, config.action_key)
        if config.episodes is not None:
            demos = first_episodes(demos, config.episodes)
        if config.successful_only:
            demos = successful_episodes(demos)
    except ValueError as error:
        raise fail(f"--demos {config.demos}: {error}") from None
    job = training.job(config, demos, generator)
    out = Path(config.out)
    latest, start = out / "latest.pt", 0
    init = None
    if config.init is not None and not latest.exists():
        init = initial_weights(config.init, config.task, job)
        print(f"starting from the weights of {config.init} (sha256 {init['hash'][:16]}...)")
    optimizer = torch.optim.AdamW(job.params, lr=config.lr, weight_decay=config.weight_decay)
    ema = EMA(job.params) if config.ema else None
    if latest.exists():
        saved = read_checkpoint(latest, kind=training.kind, task=config.task)
        if saved["spec"] != job.spec:
            raise fail(f"{latest} was trained with {saved['spec']}, not {job.spec}; use another --out to start afresh")
        if job.base is not None and saved["base"]["hash"] != read_checkpoint(job.base, kind="base")["hash"]:
            raise fail(f"{latest} was trained on the base {saved['base']['path']} (sha256 "
                       f"{saved['base']['hash'][:16]}...), not on --base {job.base}; use another --out to start afresh")
        if ("ema" in saved["train"]) != (ema is not None):
            raise fail(f"{latest} was trained {'with' if 'ema' in saved['train'] else 'without'} --ema; "
                       "resume it the same way or use another --out")
        saved_args = saved["train"].get("args", {})
        for name, default in training.data.items():
            if saved_args.get(name, default) != getattr(config, name):
                raise fail(f"{latest} was trained with --{name.replace('_', '-')} {saved_args.get(name, default)}, "
                           f"not {getattr(config, name)}; resume it the same way or use another --out")
        job.load_state(saved["state"])
        if ema is not None:  # the checkpoint's weights are the averages; the trained ones are kept beside them
            ema.load_state_dict(saved["train"]["ema"])
            with torch.no_grad():
                for param, trained in zip(job.params, saved["train"]["trained"], strict=True):
                    param.copy_(trained)
        optimizer.load_state_dict(saved["train"]["optimizer"])
        generator.set_state(saved["train"]["generator"])
        torch.set_rng_state(saved["train"]["torch_rng"])
        start = saved["train"]["step"]
        init = saved["train"].get("init")
        print(f"resuming from {latest} at step {start}")
        final = out / "final.pt"
        if start >= config.steps and final.exists() and read_checkpoint(final)["train"].get("step") == start:
            # rewriting it would change its bytes (the arguments saved with it grow as the command does),
            # and every results cell names the file's hash
            print(f"{final} is already trained to step {start}; left as it is (a larger --steps trains further)")
            return

    def save(path: Path, step: int) -> None:
        train = {"step": step, "optimizer": optimizer.state_dict(), "generator": generator.get_state(),
                 "torch_rng": torch.get_rng_state(), "args": asdict(config)}
        if ema is not None:
            train.update(ema=ema.state_dict(), trained=[p.detach().clone() for p in job.params])
        if init is not None:
            train["init"] = init
        with ema.applied() if ema is not None else contextlib.nullcontext():
            save_checkpoint(path, kind=training.kind, task=config.task, spec=job.spec, state=job.state(),
                            base=job.base, train=train)

    if config.logger == "csv":
        trim_csv_log(out / training.kind, start)
    logger = get_logger(config.logger, logger_name=str(out), experiment_name=training.kind)
    logger.log_hparams({k: v for k, v in asdict(config).items() if v is not None})
    job.module.train()

    def train_step(step: int) -> None:
        for group in optimizer.param_groups:
            group["lr"] = learning_rate(step, config.lr, config.warmup_steps, config.steps, config.lr_schedule)
        loss = job.loss(job.buffer.sample())
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if ema is not None:
            ema.update()
        if (step + 1) % config.log_every == 0 or step + 1 == config.steps:
            logger.log_scalar("loss", loss.item(), step=step + 1)
            logger.log_scalar("lr", optimizer.param_groups[0]["lr"], step=step + 1)
            bar.set_postfix(loss=f"{loss.item():.4f}")

    bar = progress_bar(config.steps, f"train {config.method}", initial=start, disable=config.no_progress)
    saved_at = time.monotonic()
    with finishing_the_step_on_ctrl_c() as stop:
        for step in range(start, config.steps):
            train_step(step)
            bar.update(1)
            done = step + 1
            if stop.requested:
                bar.close()
                save(latest, done)
                raise Interrupted(done, latest)
            if done < config.steps and (done % config.save_every == 0
                                        or time.monotonic() - saved_at >= 60 * config.save_minutes):
                save(latest, done)
                saved_at = time.monotonic()
    bar.close()
    save(latest, max(start, config.steps))
    save(out / "final.pt", max(start, config.steps))
    print(f"wrote {out / 'final.pt'}")


def initial_weights(path: str, task: str, job) -> dict:
    """Loads the weights of the base checkpoint ``path`` into ``job`` (a base training of the same
    spec; float16 weights load into its float32 parameters); returns its provenance,
    ``{"path", "hash"}``, for the run's checkpoints."""
    from rapac_rl.arguments import fail
    from rapac_rl.policies.checkpoint import CheckpointError, read_checkpoint

    try:
        data = read_checkpoint(path, kind="base", task=task)
    except FileNotFoundError:
        raise fail(f"--init {path}: no such file") from None
    except CheckpointError as error:
        raise fail(f"--init {path}: {error}") from None
    if data["spec"] != job.spec:
        raise fail(f"--init {path} is a base of {data['spec']}, not of this run's {job.spec}")
    job.load_state(data["state"])
    return {"path": str(path), "hash": data["hash"]}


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


if __name__ == "__main__":
    sys.exit(main())
