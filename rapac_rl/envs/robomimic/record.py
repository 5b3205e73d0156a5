"""``python -m rapac_rl.envs.robomimic.record --task can ...``: an alias of ``python -m rapac_rl.demos
robomimic/can ...`` (:mod:`rapac_rl.cli.robomimic_demos`), kept for the scripts that call it."""

from __future__ import annotations

import sys

PROG = "python -m rapac_rl.envs.robomimic.record"


def main(argv: list[str] | None = None) -> int:
    from rapac_rl.arguments import ArgumentParser
    from rapac_rl.cli.demos import main as demos
    from rapac_rl.envs.robomimic.tasks import TASKS

    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0].replace("\n", " "),
                            epilog="Every other flag as python -m rapac_rl.demos (--episodes, --out, --seed, "
                            "--keep-failures, --max-attempts, --from-record, --save-record, --workers).")
    parser.add_argument("--task", required=True, choices=TASKS)
    known, rest = parser.parse_known_args(argv)
    return demos([f"robomimic/{known.task}", *rest], prog=PROG)


if __name__ == "__main__":
    sys.exit(main())
