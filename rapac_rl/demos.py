"""``python -m rapac_rl.demos``: an alias of :mod:`rapac_rl.cli.demos`, where the program lives."""

import sys

from rapac_rl.cli.demos import main

if __name__ == "__main__":
    sys.exit(main())
