"""``python -m rapac_rl.eval``: success rate versus inference delay, from delayed rollouts.

Every cell (task, method, delay, seed) runs ``--episodes`` episodes through
``DelayedActionChunk`` with torchrl collectors and is appended to ``OUT/results.json`` as
soon as it finishes. A rerun reuses a stored cell only when everything that determines its
numbers is the same (:data:`rapac_rl.results.IDENTITY`: the settings, the protocol version
and the content hash of every checkpoint it loads); cells made with other settings stay
beside the new ones. A table (mean [standard error], +- std across seeds when there are
several, and with several tasks their equal-weight mean) is printed and
``OUT/success_vs_delay.png`` is drawn.
"""

from __future__ import annotations

import argparse
import functools
import math
import shlex
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from rapac_rl.arguments import ArgumentParser, fail, int_list, one_line_errors, positive_int

if TYPE_CHECKING:
    from rapac_rl.transforms import DelayEstimator, DelayModel

DEFAULT_TASK = "kinetix/cartpole_thrust"
DEFAULT_CHECKPOINTS = Path("pretrained")
"""The small checkpoint set shipped with the repository (one training seed on the default task)."""

parse_int_list = int_list


def parse_tasks(text: str) -> list[str]:
    """``"kinetix/a,kinetix/b"`` -> both; ``"kinetix/all"`` -> the 12 Kinetix levels."""
    from rapac_rl.envs import list_envs

    known = list_envs()
    tasks: list[str] = []
    for name in filter(None, text.split(",")):
        if name.endswith("/all"):
            family = [t for t in known if t.startswith(name[: -len("all")])]
            if not family:
                raise argparse.ArgumentTypeError(f"no tasks in family {name!r}; known: {_families(known)}")
            tasks += family
        elif name in known:
            tasks.append(name)
        else:
            same_family = [t for t in known if t.partition("/")[0] == name.partition("/")[0]]
            raise argparse.ArgumentTypeError(
                f"unknown task {name!r}; known: {', '.join(same_family or known)}")
    if not tasks:
        raise argparse.ArgumentTypeError(f"no task in {text!r}")
    return list(dict.fromkeys(tasks))


def _families(names: list[str]) -> str:
    return ", ".join(f"{f}/all" for f in dict.fromkeys(n.partition("/")[0] for n in names))


def checkpoint_roots(text: str) -> tuple[Path, ...]:
    """``--checkpoints``: comma-separated folders."""
    roots = tuple(Path(part) for part in text.split(",") if part)
    if not roots:
        raise argparse.ArgumentTypeError(f"give at least one folder, got {text!r}")
    return roots


def parse_sampler(text: str) -> tuple[str, int]:
    """``"ddpm:100"`` -> ("ddpm", 100)."""
    name, _, steps = text.partition(":")
    if name not in ("ddpm", "ddim") or not steps.isdigit() or not 1 <= int(steps) <= 100:
        raise argparse.ArgumentTypeError(f"expected ddim:<steps> or ddpm:<steps> with 1 <= steps <= 100, got {text!r}")
    return name, int(steps)


def delayed_env(task: str, num_envs: int, action_noise: float, horizon: int, execute: int, delay: int | DelayModel,
                alignment: str, corrector=None, estimator: DelayEstimator | None = None, **env_kwargs):
    """``task``'s env with ``num_envs`` copies, the method's env-side transforms and the executor.

    ``delay`` is a fixed delay in control steps or a delay model (the true delay of every
    request); with an ``estimator`` the policy is told its estimate instead.

    A module-level function, so that ``functools.partial`` of it reaches collector workers
    (``--workers``). RoboMimic's copies are stepped one after the other in this process
    (``SerialEnv``) unless ``env_kwargs`` say ``parallel=True``: on few cores, processes of
    their own cost more than they give (``benchmarks/robomimic_cost.py``).
    """
    from torchrl.envs import Compose

    from rapac_rl.envs import make_env
    from rapac_rl.transforms import DelayedActionChunk

    in_process = {"parallel": False} if task.startswith("robomimic/") and num_envs > 1 else {}
    env = make_env(task, num_envs=num_envs, action_noise=action_noise, **(in_process | env_kwargs))
    executor = DelayedActionChunk(horizon, execute, delay, alignment=alignment, estimator=estimator)
    return env.append_transform(Compose(corrector(), executor) if corrector else executor)


def method_sets() -> dict[tuple[str, ...], list]:
    """The registered methods grouped by the tasks they run on, in registration order."""
    from rapac_rl.methods import all_methods

    sets: dict[tuple[str, ...], list] = {}
    for method in all_methods():
        sets.setdefault(method.tasks, []).append(method)
    return sets


def format_methods() -> str:
    """The table ``--list-methods`` prints: every method, where it runs and what it loads."""
    rows = [("method", "label", "alignment", "checkpoint", "runs on", "description")]
    for tasks, methods in method_sets().items():
        rows += [(m.name + ("*" if m.default else ""), m.label, m.alignment, m.folder or "-", ", ".join(tasks),
                  m.description) for m in methods]
    widths = [max(len(row[i]) for row in rows) for i in range(5)]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)) + "  " + row[5] for row in rows]
    return "\n".join([*lines, "", "*: compared when --methods is not given. checkpoint: the folder of "
                       "CHECKPOINTS/<task>/seed<s>/ whose final.pt it loads (python -m rapac_rl.train <folder>)."])


class ListMethods(argparse.Action):
    """``--list-methods``: prints :func:`format_methods` and exits, like ``--help``."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        print(format_methods())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    from rapac_rl.methods import default_methods, methods_for
    from rapac_rl.profiles import PROFILES, profile

    default = profile(DEFAULT_TASK)
    compared = ", ".join(methods_for(DEFAULT_TASK)[m].label for m in default_methods(DEFAULT_TASK))
    parser = ArgumentParser(
        prog="python -m rapac_rl.eval",
        description=__doc__.split("\n\n")[0] + f"\n\nWith no arguments: {compared} on {DEFAULT_TASK} from the "
        f"shipped checkpoints ({DEFAULT_CHECKPOINTS}/), d = {default.delays[0]}..{default.delays[-1]}, 200 episodes "
        "per cell. gym/Pendulum-v1 compares a scripted planner (naive, pending-aware, response-blind).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    methods = "; ".join(f"{', '.join(tasks)}: {', '.join(m.name for m in ms)} (default: "
                        f"{', '.join(m.name for m in ms if m.default) if not all(m.default for m in ms) else 'all'})"
                        for tasks, ms in method_sets().items())
    delays = ", ".join(f"{p.delays[0]}-{p.delays[-1]} on {p.family}" for p in PROFILES.values())
    parser.add_argument("--task", type=parse_tasks, default=[DEFAULT_TASK],
                        help="environment name(s), comma-separated: gym/Pendulum-v1, kinetix/<level> "
                        "(kinetix/all: the 12 levels) or robomimic/can|square|transport "
                        f"(default: {DEFAULT_TASK})")
    parser.add_argument("--methods", default=None, help=f"comma-separated methods; {methods}")
    parser.add_argument("--list-methods", action=ListMethods,
                        help="list every method: where it runs, its alignment and the checkpoint it loads; then exit")
    parser.add_argument("--delays", type=int_list, default=None,
                        help=f"delays d in control steps, each in 0..K (--execute), e.g. 0-4 or 0,2,4 (default: the "
                        f"task family's: {delays})")
    parser.add_argument("--seeds", type=int_list, default=[0],
                        help="non-negative seeds, e.g. 0,1,2 or 0-2: the training seed of learned methods' "
                        "checkpoints (as python -m rapac_rl.train --seed), and the rollout seed (default: 0)")
    parser.add_argument("--episodes", type=positive_int, default=200, help="episodes per cell, >= 1 (default: %(default)s)")
    parser.add_argument("--horizon", type=positive_int, default=None,
                        help=f"chunk length H, >= K (default: the task family's: {family_values('horizon')})")
    parser.add_argument("--execute", type=positive_int, default=None,
                        help=f"steps between requests K, 1..H (default: the task family's: {family_values('execute')})")
    parser.add_argument("--action-noise", type=float, default=None,
                        help="std >= 0 of noise on executed actions (default: the task family's: "
                        f"{family_values('action_noise')}; Kinetix's is RTC's)")
    parser.add_argument("--noise-scale", type=float, default=None,
                        help="learned policies: scale >= 0 of the sampler's initial noise, 0 for the deterministic "
                        f"chunk (default: the task family's: {family_values('noise_scale')})")
    parser.add_argument("--sampler", type=parse_sampler, default=None, metavar="NAME:STEPS",
                        help="diffusion (RoboMimic) bases: sample with ddim:<steps> or ddpm:<steps>, 1..100 steps, "
                        "instead of the checkpoint's own sampler; ddpm:100 is the paper's (default: the "
                        "checkpoint's, ddim:10 for the cpu size)")
    parser.add_argument("--num-envs", type=positive_int, default=25, help="env copies per worker (default: %(default)s)")
    parser.add_argument("--workers", type=positive_int, default=1,
                        help="collector processes; >1 uses MultiSyncCollector (default: %(default)s)")
    parser.add_argument("--threads", type=positive_int, default=1,
                        help="torch CPU threads per process (default: %(default)s; more threads than free cores "
                        "slows small policies down many times over)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: runs/eval/<task>, runs/eval/<family>_<n>tasks for several)")
    parser.add_argument("--checkpoints", type=checkpoint_roots, default=(DEFAULT_CHECKPOINTS,),
                        metavar="DIR[,DIR...]",
                        help="trained policies, as DIR/<task>/seed<s>/<trained>/final.pt; with several DIRs a seed's "
                        "folder is taken from the first that holds it (e.g. pretrained,checkpoints: seed 0 "
                        "shipped, the other seeds trained here); python -m rapac_rl.train writes them under "
                        f"checkpoints/ in docs/results (default: {DEFAULT_CHECKPOINTS}, the shipped set)")
    parser.add_argument("--overwrite", action="store_true",
                        help="run every cell again, replacing the stored records of the same cells")
    parser.add_argument("--stored-only", action="store_true",
                        help="run no cell: print the table and draw the plot of the cells already stored in "
                             "OUT/results.json (a sweep in progress; a missing cell shows as -)")
    parser.add_argument("--ablation", action="store_true",
                        help="run the cumulative variants of the paper's Table I instead of --methods and print that table")
    add_backend_arguments(parser)
    parser.add_argument("--remote", default=None, metavar="ws://HOST:PORT",
                        help="evaluate the method python -m rapac_rl.serve serves there, in wall-clock time at "
                        "--control-hz: --delays are then the delays the client expects (conditions on), records add "
                        "the measured ones and OUT/traces/ the round trips (docs/remote.md)")
    parser.add_argument("--control-hz", type=float, default=30.0,
                        help="with --remote: control steps per second, > 0 (default: %(default)s, Kinetix's rate)")
    return parser


def family_values(name: str) -> str:
    """``"8 on kinetix, 16 on robomimic, ..."``: a profile field of every task family, for ``--help``."""
    from rapac_rl.profiles import PROFILES

    return ", ".join(f"{getattr(p, name):g} on {p.family}" for p in PROFILES.values())


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """``--backend`` and ``--address``: where the cells run (:func:`run_cells`)."""
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="local: the cells one after the other in this process; ray: every cell a Ray task "
                        "(pip install 'rapac-rl[ray]'), a killed worker's cell retried (default: %(default)s)")
    parser.add_argument("--address", default=None,
                        help="with --backend ray: the Ray cluster to join ('auto': the one started with ray start; "
                        "default: a local Ray on this machine's cores). Its workers need rapac_rl and --checkpoints")


def check_backend(args: argparse.Namespace) -> None:
    """``--address`` only with ``--backend ray`` (checked before the heavy imports)."""
    if args.address is not None and args.backend != "ray":
        raise fail(f"--address {args.address} needs --backend ray")


@dataclass
class Plan:
    """What a checked command runs: its cells (identity entries of each), where, and how."""

    tasks: list[str]
    methods: list[str]
    cells: list[dict]
    out: Path
    args: argparse.Namespace


def resolve_chunking(args: argparse.Namespace) -> None:
    """Fills in H, K and the delays from the tasks' profiles and checks 0 <= d <= K <= H."""
    from rapac_rl.profiles import profile

    chunking = {(profile(t).horizon, profile(t).execute) for t in args.task}
    if len(chunking) > 1 and (args.horizon is None or args.execute is None):
        raise fail(f"--task mixes tasks with different chunk defaults {sorted(chunking)}; pass --horizon and --execute")
    delays = {profile(t).delays for t in args.task}
    if len(delays) > 1 and args.delays is None:
        raise fail(f"--task mixes tasks with different default delays {sorted(delays)}; pass --delays")
    first = profile(args.task[0])
    args.horizon = first.horizon if args.horizon is None else args.horizon
    args.execute = first.execute if args.execute is None else args.execute
    args.delays = list(first.delays) if args.delays is None else args.delays
    if args.execute > args.horizon:
        raise fail(f"--execute K={args.execute} must be at most --horizon H={args.horizon} "
                   "(a request every K steps consumes K actions of an H-action chunk)")
    if max(args.delays) > args.execute:
        raise fail(f"--delays must lie in 0..execute={args.execute}, got {args.delays}")


def resolve_noise(args: argparse.Namespace) -> None:
    """Checks --noise-scale and --action-noise (the per-task defaults are filled in per cell)."""
    from rapac_rl.policies.generator_actor import check_noise_scale

    if args.noise_scale is not None:
        try:
            check_noise_scale(args.noise_scale)
        except ValueError as error:
            raise fail(f"--noise-scale: {error}") from None
    if args.action_noise is not None and not args.action_noise >= 0:
        raise fail(f"--action-noise must be >= 0, got {args.action_noise}")


def served_metadata(args: argparse.Namespace) -> dict | None:
    """With ``--remote``: the hello of the server there, after checking the flags that go with it."""
    if args.remote is None:
        return None
    from rapac_rl.remote import PolicyClient

    if not 0 < args.control_hz < math.inf:
        raise fail(f"--control-hz must be a finite number > 0, got {args.control_hz}")
    if args.ablation:
        raise fail("--ablation runs several methods; --remote evaluates the one method a server serves")
    if args.workers != 1:
        raise fail(f"--remote runs one control loop in this process; --workers must be 1, got {args.workers}")
    if args.backend != "local":
        raise fail(f"--remote runs its control loop in this process; it does not combine with --backend {args.backend}")
    try:
        with PolicyClient(args.remote) as client:
            return client.metadata
    except (OSError, ValueError) as error:  # unreachable, or not a ws://HOST:PORT address
        raise fail(f"--remote {args.remote}: {error}") from None


def resolve_methods(args: argparse.Namespace, served: dict | None = None) -> list[str]:
    """The method ids to run, checked against the tasks' methods (with ``--remote``, the served one by default)."""
    from rapac_rl.methods import ablation_rows, default_methods, methods_for

    tasks = args.task
    try:
        sets = [methods_for(t) for t in tasks]
    except ValueError as error:
        raise fail(str(error)) from None
    available = sets[0]
    if any(list(other.values()) != list(available.values()) for other in sets):
        raise fail(f"--task mixes tasks with different method sets: {tasks}")
    if args.ablation:
        if len(args.delays) < 2:
            raise fail(f"--ablation needs at least two delays, got {args.delays}")
        return [m for _, m in ablation_rows(tasks[0])]
    if args.methods:
        names = [m for m in args.methods.split(",") if m]
    else:
        names = [served["method"]] if served else default_methods(tasks[0])
    unknown = [m for m in names if m not in available]
    if unknown:
        raise fail(f"unknown method(s) {unknown} for {tasks[0]}; available: {', '.join(available)}")
    return list(dict.fromkeys(names))


def output_folder(args: argparse.Namespace) -> Path:
    """``--out``, or the default folder of the tasks, checked to be writable."""
    tasks = args.task
    out = args.out or Path("runs/eval") / (
        tasks[0].replace("/", "_") if len(tasks) == 1 else f"{tasks[0].split('/')[0]}_{len(tasks)}tasks")
    try:
        out.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=out).close()
    except OSError as error:
        raise fail(f"--out {out}: cannot write there ({error.strerror or error})") from None
    return out


def checkpoint_hashes(args: argparse.Namespace, methods: list[str]) -> dict[tuple, dict[str, str]]:
    """Per (task, seed, trained checkpoint): the SHA-256 of every file loading it reads.

    Every checkpoint the command needs is checked here, before any rollout; all the missing or
    unusable ones are reported together.
    """
    from rapac_rl.methods import MethodContext, checkpoint_path, methods_for
    from rapac_rl.policies.checkpoint import CheckpointError, file_hash, loaded_files

    hashes, problems = {}, []
    for task in args.task:
        trained = dict.fromkeys(methods_for(task)[m].folder for m in methods)
        for seed in args.seeds:
            for name in filter(None, trained):
                path = checkpoint_path(MethodContext(task, seed, args.horizon, args.execute, args.checkpoints), name)
                try:
                    hashes[(task, seed, name)] = {str(f): file_hash(f) for f in loaded_files(path, task=task)}
                except FileNotFoundError as error:  # the checkpoint, or the base an adapter names
                    problems.append(f"{path} is missing" if not path.exists() else str(error))
                except CheckpointError as error:
                    problems.append(str(error))
    if problems:
        raise fail(f"{len(problems)} checkpoint(s) cannot be used: {'; '.join(problems)}. Train them with "
                   "python -m rapac_rl.train (docs/results/kinetix.md) or pass --checkpoints DIR")
    return hashes


def plan(args: argparse.Namespace) -> Plan:
    """Checks everything the command needs before the first rollout and lists its cells."""
    resolve_chunking(args)
    resolve_noise(args)
    served = served_metadata(args)
    methods = resolve_methods(args, served)
    args.out = output_folder(args)
    hashes = checkpoint_hashes(args, methods)
    cells = [make_cell(args, hashes, task, name, delay, seed)
             for task in args.task for seed in args.seeds for name in methods for delay in args.delays]
    if served:
        from rapac_rl.remote.evaluation import check_served

        for cell in cells:
            try:
                check_served(served, cell, args.remote)
            except ValueError as error:
                raise fail(str(error)) from None
    return Plan(args.task, methods, cells, args.out, args)


def make_cell(args: argparse.Namespace, hashes: dict[tuple, dict[str, str]], task: str, method: str,
              delay: int | DelayModel, seed: int, estimator: DelayEstimator | None = None) -> dict:
    """One cell's identity (:data:`rapac_rl.results.IDENTITY`) from the checked ``args`` and
    :func:`checkpoint_hashes`, and the checkpoint file it loads.

    A delay model or an estimator is stored by its ``repr``; the objects themselves travel
    with the cell under ``"executor"``, which :func:`run_cell` uses and leaves out of the record.
    """
    from rapac_rl.methods import MethodContext, checkpoint_path, methods_for
    from rapac_rl.profiles import profile
    from rapac_rl.results import PROTOCOL

    trained = methods_for(task)[method].folder
    ctx = MethodContext(task, seed, args.horizon, args.execute, args.checkpoints)
    cell = {
        "task": task, "method": method, "delay": delay if isinstance(delay, int) else repr(delay), "seed": seed,
        "episodes": args.episodes, "horizon": args.horizon, "execute": args.execute,
        "action_noise": profile(task).action_noise if args.action_noise is None else args.action_noise,
        "noise_scale": profile(task).noise_scale if args.noise_scale is None else args.noise_scale,
        "num_envs": args.num_envs, "workers": args.workers, "protocol": PROTOCOL,
        "checkpoints": hashes.get((task, seed, trained), {}),
        "sampler": ":".join(map(str, args.sampler)) if args.sampler else None,
        "estimator": None if estimator is None else repr(estimator),
        "remote": getattr(args, "remote", None),
        "control_hz": args.control_hz if getattr(args, "remote", None) else None,
        "checkpoint": str(checkpoint_path(ctx, trained)) if trained else None,
    }
    if not isinstance(delay, int) or estimator is not None:
        cell["executor"] = {"delay": delay, "estimator": estimator}
    return cell


def cells_to_run(store, cells: list[dict], overwrite: bool = False) -> list[dict]:
    """The cells of ``cells`` that ``store`` has no record of (all with ``overwrite``), said with :func:`describe_store`."""
    found = [] if overwrite else [store.find(c) for c in cells]
    todo = list(cells) if overwrite else [c for c, r in zip(cells, found) if r is None]
    describe_store(store, cells, [r for r in found if r is not None], todo)
    return todo


def describe_store(store, cells: list[dict], reused: list[dict], todo: list[dict]) -> None:
    """Says what of the store is reused, what is kept beside, and how to proceed."""
    from rapac_rl.results import is_legacy

    print(f"{', '.join(dict.fromkeys(c['task'] for c in cells))}: {len(cells)} cells, "
          f"{len(reused)} already in {store.path}")
    legacy = sum(map(is_legacy, reused))
    if legacy:
        print(f"  {legacy} of them are records from before protocol 2 and checkpoint hashes, reused since the "
              "settings they store, the defaults of their time and the checkpoint file they name are this "
              "command's (docs/eval.md, 'Cell identity'); --overwrite runs them again")
    differ = Counter(name for c in todo for _, names in store.variants(c) for name in names)
    if differ:
        listed = ", ".join(f"{name} ({n})" for name, n in differ.most_common())
        print(f"  stored cells of the same task, method, delay and seed differ in {listed}: they are kept, "
              "and these cells run anew beside them (another --out keeps them apart)")


def cell_label(cell: dict) -> str:
    """``"<task> <method> d=<delay>[ estimate=<estimator>] seed=<seed>"``."""
    estimate = f" estimate={cell['estimator']}" if cell.get("estimator") else ""
    return f"{cell['task']} {cell['method']} d={cell['delay']}{estimate} seed={cell['seed']}"


def run_cell(cell: dict, args: argparse.Namespace, progress: bool = True) -> dict:
    """Runs one cell's episodes (of :func:`make_cell`) with the policies under ``args.checkpoints``; returns its record.

    With an estimator the record also holds the estimation error
    (:func:`rapac_rl.rollouts.estimation_error`).
    """
    from rapac_rl.methods import MethodContext, methods_for
    from rapac_rl.rollouts import collect_episodes, estimation_error, success_rate

    task, seed = cell["task"], cell["seed"]
    executor = cell.get("executor", {})
    delay, estimator = executor.get("delay", cell["delay"]), executor.get("estimator")
    method = methods_for(task)[cell["method"]]
    sampler = parse_sampler(cell["sampler"]) if cell["sampler"] else None
    built = method.build(MethodContext(task, seed, cell["horizon"], cell["execute"], args.checkpoints,
                                       cell["noise_scale"], sampler, delay if isinstance(delay, int) else None))
    create_env = functools.partial(delayed_env, task, cell["num_envs"], cell["action_noise"], cell["horizon"],
                                   cell["execute"], delay, built.alignment, built.corrector, estimator)
    start, measured = time.time(), {}
    if cell.get("remote"):
        from rapac_rl.remote.evaluation import evaluate_remote

        trace = args.out / "traces" / f"{task.replace('/', '_')}_{cell['method']}_d{delay}_seed{seed}.json"
        records, measured = evaluate_remote(cell, create_env, trace_path=trace,
                                            description=f"{cell_label(cell)} via {cell['remote']}")
    else:
        records = collect_episodes(create_env, built.actor, cell["episodes"], num_workers=cell["workers"],
                                   seed=seed, progress=progress, description=cell_label(cell))
    rate, se = success_rate(records)
    return {k: v for k, v in cell.items() if k != "executor"} | {
        "success_rate": rate, "success_se": se,
        "mean_return": sum(r.episode_return for r in records) / len(records),
        "starved_steps": sum(r.starved_steps for r in records),
        "description": method.description,
        **({"sampler_used": built.sampler} if built.sampler else {}),
        **(estimation_error(records) if estimator is not None else {}), **measured,
        "seconds": round(time.time() - start, 2),
    }


def run_cells(work: Plan, store, todo: list[dict]) -> None:
    """Runs and stores the cells of ``todo``: one after the other in this process, or with
    ``--backend ray`` as Ray tasks (:mod:`rapac_rl.ray_backend`)."""
    from rapac_rl.progress import progress_bar

    if not todo:
        return
    if work.args.backend == "ray":
        from rapac_rl.ray_backend import run_cells_on_ray

        run_cells_on_ray(todo, store.add, work.args, address=work.args.address)
        return
    bar = progress_bar(len(todo), "cells")
    for cell in todo:
        store.add(run_cell(cell, work.args))
        bar.update(1)
    bar.close()


def interrupted(work: Plan, store, argv: list[str]) -> str:
    """The line a Ctrl-C ends with: what is saved (counted in the store itself), and the command that goes on."""
    saved = sum(type(store)(store.path).find(c) is not None for c in work.cells)
    rest = [a for a in argv if a != "--overwrite"]
    again = " (without --overwrite, so the cells it already ran again are kept)" if len(rest) < len(argv) else ""
    return (f"interrupted: {saved} of {len(work.cells)} cells are saved in {store.path}; "
            f"resume with{again}: {shlex.join(['python', '-m', 'rapac_rl.eval', *rest])}")


def report(work: Plan, store) -> None:
    """Prints the table (and Table I with --ablation) and draws the plot of the plan's cells."""
    from rapac_rl.methods import ablation_rows, methods_for
    from rapac_rl.results import format_ablation_table, format_table, plot_success_vs_delay, summarize

    args = work.args
    records = [r for r in map(store.find, work.cells) if r is not None]
    if not records:
        raise SystemExit(f"error: none of the {len(work.cells)} cells asked for is stored in {store.path}")
    labels = {m: methods_for(work.tasks[0])[m].label for m in work.methods}
    summary = summarize(records)
    print(format_table(summary, args.delays, labels))
    if args.ablation:
        delays = sorted(args.delays)
        low, high = delays[: (len(delays) + 1) // 2], delays[(len(delays) + 1) // 2 :]
        print(format_ablation_table(records, ablation_rows(work.tasks[0]), low, high,
                                    sorted({delays[0], low[-1], delays[-1]})))
    plot = work.out / "success_vs_delay.png"
    plot_success_vs_delay(summary, plot, plot_title(records), labels)
    print(f"results: {store.path}\nplot: {plot}")


def plot_title(records: list[dict]) -> str:
    first, seeds = records[0], len({r["seed"] for r in records})
    return (f"Success rate vs inference delay\nchunk H = {first['horizon']}, a request every K = {first['execute']} "
            f"steps\n{seeds} seed{'s' * (seeds > 1)} x {first['episodes']} episodes, bars: standard error")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    check_backend(args)
    import torch

    from rapac_rl.results import ResultStore

    torch.set_num_threads(args.threads)
    try:
        with one_line_errors():
            work = plan(args)
    except KeyboardInterrupt:
        print("\ninterrupted before the first cell ran: nothing new is saved", file=sys.stderr)
        return 130
    store = ResultStore(work.out / "results.json")
    todo = cells_to_run(store, work.cells, args.overwrite)
    if args.stored_only:
        print(f"--stored-only: {len(todo)} missing cells are not run")
        todo = []
    try:
        run_cells(work, store, todo)
    except KeyboardInterrupt:
        print("\n" + interrupted(work, store, argv), file=sys.stderr)
        return 130
    report(work, store)
    return 0


if __name__ == "__main__":
    sys.exit(main())
