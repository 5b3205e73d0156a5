"""Naive async: the frozen base's chunks, installed at the request step."""

from __future__ import annotations

from rapac_rl.methods.registry import Method, load_checkpoint, register

LEARNED_TASKS = ("kinetix/", "robomimic/")
"""The task families with learned policies (``CHECKPOINTS/<task>/seed<s>/<folder>/final.pt``)."""

NAIVE = register(Method(
    name="naive", label="Naive", description="frozen base policy, request-aligned (Naive async)",
    alignment="request", tasks=LEARNED_TASKS, load=load_checkpoint, reuses="base"))
