"""Print a task family's defaults (rapac_rl/profiles.py) and its methods, one value a line, for scripts.

    python -m rapac_rl.cli.profile robomimic/can delays sweep.episodes sweep.base_bar
    0 1 2 3 4 5 6 7
    50
    0.8

A tuple prints space-separated, None as an empty line; ``--shell`` prints
``profile_<field>=<value>`` assignments (dots as underscores, values shell-quoted) for
``eval``. Besides the profile's fields (``python -m rapac_rl.cli.profile TASK`` lists them
all with their values): ``methods`` (those compared by default), ``ablation_methods`` (the
other methods of Table I's rows), ``trained`` (the methods that train a checkpoint of
their own) and ``record_task`` (the task whose action record its demonstrations replay from:
a RoboMimic ``<task>_abs`` task's delta task, the task itself elsewhere).
"""

from __future__ import annotations

import argparse
import shlex
import sys

from rapac_rl.arguments import ArgumentParser, fail

PROG = "python -m rapac_rl.cli.profile"


def computed_field(task: str, name: str) -> tuple[str, ...] | str | None:
    """The computed fields (``methods``, ``ablation_methods``, ``trained``, ``record_task``); None for any other name."""
    from rapac_rl.methods import ablation_rows, default_methods, methods_for

    if name == "record_task":
        family, _, short = task.partition("/")
        if family == "robomimic":
            from rapac_rl.envs.robomimic.tasks import TASK_SPECS

            if short not in TASK_SPECS:
                raise ValueError(f"unknown RoboMimic task {task!r}; expected one of {sorted(TASK_SPECS)}")
            return TASK_SPECS[short].delta_task
        return short

    if name == "methods":
        return tuple(default_methods(task))
    if name == "ablation_methods":
        return tuple(m for _, m in ablation_rows(task) if m not in default_methods(task))
    if name == "trained":
        return tuple(n for n, m in methods_for(task).items() if m.training is not None)
    return None


def shown(value: object) -> str:
    """A value as the line it prints as."""
    if value is None:
        return ""
    if isinstance(value, tuple):
        return " ".join(map(str, value))
    return str(value)


def main(argv: list[str] | None = None) -> int:
    from rapac_rl.profiles import field_names, profile_field

    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                            formatter_class=argparse.RawDescriptionHelpFormatter,
                            epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("task", help="e.g. kinetix/cartpole_thrust")
    parser.add_argument("fields", nargs="*", help="dotted field names (default: every field, as name=value)")
    parser.add_argument("--shell", action="store_true", help="print profile_<field>=<value> assignments")
    args = parser.parse_args(argv)
    names = args.fields or [*field_names(), "methods", "ablation_methods", "trained", "record_task"]
    lines = []
    for name in names:
        try:
            computed = computed_field(args.task, name)
            value = computed if computed is not None else profile_field(args.task, name)
        except ValueError as error:
            if args.fields:
                raise fail(str(error)) from None
            continue  # a family without demos or a sweep
        if args.shell:
            lines.append(f"profile_{name.replace('.', '_')}={shlex.quote(shown(value))}")
        else:
            lines.append(shown(value) if args.fields else f"{name}={shown(value)}")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
