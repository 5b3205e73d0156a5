"""``python -m rapac_rl.eval``: an alias of :mod:`rapac_rl.cli.eval`, where the program lives."""

import sys

from rapac_rl.cli.eval import main, parse_int_list

__all__ = ["main", "parse_int_list"]

if __name__ == "__main__":
    sys.exit(main())
