"""``python -m rapac_rl.train``: an alias of :mod:`rapac_rl.cli.train`, where the program lives."""

import sys

from rapac_rl.cli.train import main

if __name__ == "__main__":
    sys.exit(main())
