"""Policies: chunk actors (base generators, RAPAC pathway and baselines come with later issues)."""

from rapac_rl.policies.chunk_actor import ChunkActor

__all__ = ["ChunkActor"]
