"""Datasets: expert demonstrations on disk (:mod:`rapac_rl.data.demos`)."""

from __future__ import annotations

from .demos import load_demos, read_metadata

__all__ = ["load_demos", "read_metadata"]
