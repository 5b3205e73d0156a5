"""``python -m rapac_rl.export``: an alias of :mod:`rapac_rl.cli.export`, where the program lives."""

import sys

from rapac_rl.cli.export import export_checkpoint, main

__all__ = ["export_checkpoint", "main"]

if __name__ == "__main__":
    sys.exit(main())
