"""``python -m rapac_rl.serve``: an alias of :mod:`rapac_rl.cli.serve`, where the program lives."""

import sys

from rapac_rl.cli.serve import main

if __name__ == "__main__":
    sys.exit(main())
