"""``python -m rapac_rl.estimation_eval``: an alias of :mod:`rapac_rl.cli.estimation_eval`, where the program lives."""

import sys

from rapac_rl.cli.estimation_eval import main

if __name__ == "__main__":
    sys.exit(main())
