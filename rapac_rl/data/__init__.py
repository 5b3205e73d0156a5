"""Datasets: expert demonstrations on disk (:mod:`rapac_rl.data.demos`) and the formats around them.

The names are imported on first use, so that a format's light tables
(:mod:`rapac_rl.data.robomimic_low_dim`) load without torch.
"""

from __future__ import annotations

import importlib

_NAMES = {"load_demos": ".demos", "read_metadata": ".demos"}


def __getattr__(name: str):
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_NAMES[name], __name__), name)


__all__ = ["load_demos", "read_metadata"]
