"""Record expert demonstrations of a task, resumably, for ``python -m rapac_rl.train --demos``.

    python -m rapac_rl.demos kinetix/cartpole_thrust --episodes 500 --out data/demos/cartpole_thrust
    python -m rapac_rl.demos robomimic/can --episodes 200 --out data/robomimic/can.hdf5

Kinetix levels are solved by the MPPI expert and stored as a memory-mapped TensorDict folder
(:mod:`rapac_rl.cli.kinetix_demos`); RoboMimic tasks by the scripted experts, in robomimic's
HDF5 layout (:mod:`rapac_rl.cli.robomimic_demos`). Running the same command again after an
interruption goes on with the missing episodes. ``--save-record`` also writes the run's
action record (bytes per step), and ``--from-record`` rebuilds the demonstrations from one,
bit for bit, instead of running the expert:

    python -m rapac_rl.demos kinetix/trampoline --out data/demos/trampoline \\
        --from-record demo_records/kinetix/trampoline.npz
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from rapac_rl.arguments import ArgumentParser, non_negative_float, non_negative_int, positive_int

PROG = "python -m rapac_rl.demos"

RECORDERS = {
    "kinetix": ("rapac_rl.cli.kinetix_demos", "record_kinetix", ("chunk", "samples", "horizon", "iterations", "from_state",
                                                          "replan_every", "action_noise", "dagger", "teacher",
                                                          "teacher_noise_scale", "teacher_execute")),
    "robomimic": ("rapac_rl.cli.robomimic_demos", "record_robomimic", ("keep_failures", "max_attempts")),
}
"""Per task family: the module and function that record its demonstrations, and the options only it reads."""


def build_parser(prog: str = PROG) -> argparse.ArgumentParser:
    from rapac_rl.profiles import PROFILES

    recorded = {f: PROFILES[f].demos for f in RECORDERS}
    parser = ArgumentParser(prog=prog, description=__doc__.split("\n")[0],
                            formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n", 2)[2])
    parser.add_argument("task", help=f"the task: {' or '.join(f'{f}/<task>' for f in recorded)}, e.g. "
                        "kinetix/cartpole_thrust")
    parser.add_argument("--episodes", type=positive_int, help="episodes in all (default: "
                        f"{', '.join(f'{d.episodes} on {f}' for f, d in recorded.items())}; with --from-record, "
                        "the record's count)")
    parser.add_argument("--out", type=Path, required=True,
                        help="output: a folder (kinetix) or an HDF5 file (robomimic), appended to")
    parser.add_argument("--seed", type=non_negative_int,
                        help="run seed (default 0, or the record's): kinetix episode e uses episode_seed(seed, e) "
                        "for the action noise and the planner, robomimic episode k uses seed + k")
    workers = "; ".join(f"{d.expert_workers or 1} for the expert and {d.replay_workers} replaying on {f}"
                        for f, d in recorded.items())
    parser.add_argument("--workers", type=positive_int,
                        help=f"processes: the expert's (kinetix) or the replay's (--from-record) (default: {workers})")
    parser.add_argument("--from-record", type=Path, metavar="NPZ",
                        help="replay the episodes of this action record instead of running the expert")
    parser.add_argument("--save-record", type=Path, metavar="NPZ", help="afterwards, write the output's action record here")
    kinetix = parser.add_argument_group("kinetix")
    kinetix.add_argument("--chunk", type=positive_int, help="episodes per stored chunk (default: 10)")
    kinetix.add_argument("--samples", type=int, help="override the planner's sample count")
    kinetix.add_argument("--horizon", type=int, help="override the planning horizon")
    kinetix.add_argument("--iterations", type=positive_int, help="override the planner's iterations per plan")
    kinetix.add_argument("--from-state", action="store_true", default=None,
                         help="plan every step from the initial plan with one fixed noise draw, so that every "
                         "label is a function of the state alone (PlannerConfig.from_state)")
    kinetix.add_argument("--replan-every", type=positive_int, metavar="K",
                         help="plan every K steps and run each plan's first K actions open loop, as a chunk "
                         "policy executing K actions per chunk does (default: 1, re-plan every step); "
                         "--iterations 8 with K = 4 is the planning budget of K = 1")
    kinetix.add_argument("--dagger", type=Path, metavar="CHECKPOINT",
                         help="record DAgger episodes: this base checkpoint's chunks run and the expert labels "
                         "every state they reach (planned_action); docs/kinetix_experts.md")
    kinetix.add_argument("--teacher", type=Path, metavar="CHECKPOINT",
                         help="record this base checkpoint's own episodes, sampled deterministically: its actions "
                         "are the labels (planned_action); docs/kinetix_experts.md")
    kinetix.add_argument("--teacher-noise-scale", type=non_negative_float,
                         help="--teacher: scale of the teacher's initial noise (default: 0, deterministic)")
    kinetix.add_argument("--teacher-execute", type=positive_int, metavar="K",
                         help="--teacher: control steps between the teacher's chunks (default: 1, a new chunk "
                         "at every step)")
    kinetix.add_argument("--action-noise", type=non_negative_float,
                         help=f"std of the noise added to every executed action (default: "
                         f"{PROFILES['kinetix'].action_noise}, the evaluation's, or the record's); larger, the expert "
                         "is recorded correcting the states the noise leads to (DART): clone its planned actions "
                         "then (python -m rapac_rl.train --action-key planned_action)")
    robomimic = parser.add_argument_group("robomimic")
    robomimic.add_argument("--keep-failures", action="store_true", default=None, help="keep failed episodes too")
    robomimic.add_argument("--max-attempts", type=positive_int, help="episodes to try in all (default: 4 x --episodes)")
    return parser


def parse_args(argv: list[str] | None = None, prog: str = PROG) -> argparse.Namespace:
    """The command's arguments, checked: a known family with a recorder, and only its options."""
    from rapac_rl.profiles import PROFILES

    parser = build_parser(prog)
    args = parser.parse_args(argv)
    family, _, name = args.task.partition("/")
    if family not in RECORDERS or not name:
        parser.error(f"expected {' or '.join(f'{f}/<task>' for f in RECORDERS)}, got {args.task!r}")
    for other, (_, _, options) in RECORDERS.items():
        given = [o for o in options if getattr(args, o) is not None]
        if other != family and given:
            parser.error(f"--{given[0].replace('_', '-')} applies to {other} demonstrations, not to {args.task}")
    demos = PROFILES[family].demos
    if args.workers is None:
        args.workers = demos.replay_workers if args.from_record else demos.expert_workers or 1
    elif args.workers > 1 and not args.from_record and demos.expert_workers is None:
        parser.error(f"--workers {args.workers}: the {family} expert runs in one process; more replay an action "
                     "record (--from-record)")
    return args


def main(argv: list[str] | None = None, prog: str = PROG) -> int:
    args = parse_args(argv, prog)
    module, function, _ = RECORDERS[args.task.partition("/")[0]]
    getattr(importlib.import_module(module), function)(args)
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
