"""Cloud inference: a policy server, its client, and a wall-clock control loop driving an env through it."""

from rapac_rl.remote.actor import RemoteActor
from rapac_rl.remote.client import PolicyClient, Reply, ServerError
from rapac_rl.remote.server import PolicyServer, actor_metadata

__all__ = ["PolicyClient", "PolicyServer", "RemoteActor", "Reply", "ServerError", "actor_metadata"]
