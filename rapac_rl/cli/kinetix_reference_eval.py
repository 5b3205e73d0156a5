"""``python -m rapac_rl.cli.kinetix_reference_eval``: the port's trained policies in the original Kinetix.

For each level, method and delay d, runs the method's checkpoints through the same
``DelayedActionChunk`` (H, K, action noise and alignment as ``python -m rapac_rl.eval``
uses on Kinetix) in the pymunk port and in the original Kinetix
(:class:`~rapac_rl.envs.kinetix.reference_env.ReferenceKinetixEnv`, a subprocess of the
reference venv made by ``scripts/kinetix_reference_setup.sh``), with the same seeds, and
writes both success rates to ``<out>/<tag>.json`` and ``<out>/<tag>.txt`` (atomically,
after every cell). A policy that keeps its success and its delay sensitivity in the
original is evidence that the port is faithful.

The same command run again resumes: a stored cell is kept when it was run with the same
episodes, env copies and seed, the same checkpoint files (by SHA-256) and the current
evaluation protocol (:data:`rapac_rl.results.PROTOCOL`); every other cell it names runs again.
Cells of levels, methods and delays the command does not name stay in the file.

Example (from a shell):
    python -m rapac_rl.cli.kinetix_reference_eval --levels cartpole_thrust --methods naive,rapac \\
        --delays 0-4 --episodes 50 --tag policies
"""

from __future__ import annotations

import functools
import json
import shlex
import sys
from pathlib import Path

from rapac_rl.arguments import ArgumentParser, fail, int_list, one_line_errors, positive_int
from rapac_rl.cli.kinetix_fidelity import write_results

SIMULATORS = ("port", "reference")


def parse_args(argv: list[str] | None = None):
    from rapac_rl.envs.kinetix import LEVELS
    from rapac_rl.profiles import KINETIX

    parser = ArgumentParser(prog="python -m rapac_rl.cli.kinetix_reference_eval",
                            description="Success versus delay of trained policies in the pymunk port "
                                        "and in the original Kinetix.")
    parser.add_argument("--levels", nargs="+", default=["cartpole_thrust"], metavar="LEVEL", choices=LEVELS,
                        help="levels, space-separated (default: cartpole_thrust); each needs its methods' "
                             "checkpoints of --seed under --checkpoints")
    parser.add_argument("--methods", default="naive,rapac",
                        help="comma-separated methods of python -m rapac_rl.eval (default: naive,rapac)")
    parser.add_argument("--delays", type=int_list, default=list(KINETIX.delays),
                        help=f"delays d, each in 0..{KINETIX.execute}, e.g. 0-4 (default: 0-4)")
    parser.add_argument("--episodes", type=positive_int, default=50, help="episodes per cell, >= 1 (default: 50)")
    parser.add_argument("--num-envs", type=positive_int, default=25, help="env copies per cell (default: 25)")
    parser.add_argument("--seed", type=int, default=0, help="checkpoint seed and rollout seed (default: 0)")
    parser.add_argument("--checkpoints", type=Path, default=Path("pretrained"),
                        help="checkpoint root, as python -m rapac_rl.eval (default: pretrained)")
    parser.add_argument("--out", type=Path, default=Path("results/kinetix_fidelity"),
                        help="folder for <tag>.json and <tag>.txt (default: results/kinetix_fidelity)")
    parser.add_argument("--tag", default="policies", help="name of the result files (default: policies)")
    args = parser.parse_args(argv)
    args.methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    from rapac_rl.methods import methods_for

    known = methods_for("kinetix/cartpole_thrust")
    unknown = [m for m in args.methods if m not in known]
    if unknown or not args.methods:
        parser.error(f"--methods {','.join(args.methods) or repr('')}: not Kinetix methods; choose of {', '.join(known)}")
    if any(d > KINETIX.execute for d in args.delays):
        parser.error(f"--delays {args.delays}: each must be <= K = {KINETIX.execute}")
    if not args.tag or "/" in args.tag:
        parser.error(f"--tag {args.tag!r}: need a plain file name")
    return args


def delayed_env(level: str, simulator: str, num_envs: int, delay: int, alignment: str, corrector=None):
    """The level in the port or the reference, with the method's env-side transforms and the executor."""
    from torchrl.envs import Compose

    from rapac_rl.envs.kinetix import KinetixEnv
    from rapac_rl.envs.kinetix.reference_env import ReferenceKinetixEnv
    from rapac_rl.profiles import KINETIX
    from rapac_rl.transforms import DelayedActionChunk

    kind = ReferenceKinetixEnv if simulator == "reference" else KinetixEnv
    env = kind(level, num_envs, action_noise=KINETIX.action_noise)
    executor = DelayedActionChunk(KINETIX.horizon, KINETIX.execute, delay, alignment=alignment)
    return env.append_transform(Compose(corrector(), executor) if corrector else executor)


def table(results: dict) -> str:
    """The readable table of a results dict (what ``<tag>.txt`` holds)."""
    lines = [f"$ {results['command']}", "success rate [standard error] per delay d, port | reference", ""]
    delays = results["delays"]
    lines.append(f"{'level':18} {'method':8} " + " ".join(f"{'d=' + str(d):>25}" for d in delays))
    for level, methods in results["levels"].items():
        for method, cells in methods.items():
            row = []
            for d in delays:
                pair = [cells.get(f"{sim}/{d}") for sim in SIMULATORS]
                row.append(" | ".join("-" if c is None else f"{c['success_rate']:.2f} [{c['success_se']:.2f}]"
                                      for c in pair))
            lines.append(f"{level:18} {method:8} " + " ".join(f"{r:>25}" for r in row))
    return "\n".join(lines) + "\n"


def stored_results(path: Path, args) -> dict | None:
    """An earlier run's ``<tag>.json`` to resume from (None if there is none).

    Refuses (naming the entry) a file written with other episodes, env copies or seed.
    """
    if not path.exists():
        return None
    stored = json.loads(path.read_text())
    wanted = {"episodes": args.episodes, "num_envs": args.num_envs, "seed": args.seed}
    differ = [f"--{k.replace('_', '-')} {v} (it has {stored.get(k)})" for k, v in wanted.items() if stored.get(k) != v]
    if differ:
        raise fail(f"{path} was written with other settings than {', '.join(differ)}; pass another --tag "
                   "to keep both")
    return stored


def checkpoint_hashes(task: str, method: str, args) -> dict[str, str]:
    """The SHA-256 of every file that loading ``method``'s checkpoint of ``task`` reads."""
    from rapac_rl.methods import MethodContext, checkpoint_path, methods_for
    from rapac_rl.policies.checkpoint import file_hash, loaded_files
    from rapac_rl.profiles import KINETIX

    folder = methods_for(task)[method].folder
    if not folder:
        return {}
    path = checkpoint_path(MethodContext(task, args.seed, KINETIX.horizon, KINETIX.execute, args.checkpoints), folder)
    with one_line_errors():
        return {str(f): file_hash(f) for f in loaded_files(path, task=task)}


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    from rapac_rl.envs.kinetix.reference import ReferenceError, reference_available
    from rapac_rl.methods import MethodContext, methods_for
    from rapac_rl.profiles import KINETIX
    from rapac_rl.results import PROTOCOL
    from rapac_rl.rollouts import collect_episodes, success_rate

    if not reference_available():
        raise fail("the Kinetix reference is not installed: run scripts/kinetix_reference_setup.sh")
    command = "python -m rapac_rl.cli.kinetix_reference_eval " + shlex.join(sys.argv[1:] if argv is None else argv)
    # the cells of other levels, methods and delays that an earlier run stored are kept as they are
    stored = stored_results(args.out / f"{args.tag}.json", args) or {"delays": [], "levels": {}}
    results = {"command": command, "delays": sorted(set(stored["delays"]) | set(args.delays)),
               "episodes": args.episodes, "num_envs": args.num_envs, "seed": args.seed, "levels": stored["levels"]}
    for level in args.levels:
        task = f"kinetix/{level}"
        for method in args.methods:
            cells = results["levels"].setdefault(level, {}).setdefault(method, {})
            identity = {"checkpoints": checkpoint_hashes(task, method, args), "protocol": PROTOCOL}
            for delay in args.delays:
                if all(cells.get(f"{simulator}/{delay}", {}).get("identity") == identity for simulator in SIMULATORS):
                    continue
                with one_line_errors():
                    built = methods_for(task)[method].build(MethodContext(
                        task, args.seed, KINETIX.horizon, KINETIX.execute, args.checkpoints, KINETIX.noise_scale,
                        delay=delay))
                for simulator in SIMULATORS:
                    create = functools.partial(delayed_env, level, simulator, args.num_envs, delay,
                                               built.alignment, built.corrector)
                    try:
                        records = collect_episodes(create, built.actor, args.episodes, seed=args.seed,
                                                   description=f"{level} {method} d={delay} {simulator}")
                    except ReferenceError as error:
                        raise fail(str(error)) from None
                    rate, se = success_rate(records)
                    cells[f"{simulator}/{delay}"] = {"success_rate": rate, "success_se": se,
                                                     "mean_length": sum(r.length for r in records) / len(records),
                                                     "identity": identity}
                    write_results(args.out, args.tag, results, table)
    print(table(results))


if __name__ == "__main__":
    main()
