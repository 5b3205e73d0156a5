"""Cloud inference: a policy server, its client, and a wall-clock control loop driving an env through it.

The names are imported on first use, so that ``python -m rapac_rl.cli.latency_proxy`` starts
without loading torch.
"""

import importlib

from rapac_rl.extras import extra_required

_NAMES = {
    "PolicyClient": "client", "Reply": "client", "ServerError": "client",
    "PolicyServer": "server", "actor_metadata": "server",
    "RemoteActor": "actor",
    "RemoteControlLoop": "control_loop", "RemoteEpisodeRecord": "control_loop",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str):
    if name not in _NAMES:
        raise AttributeError(f"module 'rapac_rl.remote' has no attribute {name!r}")
    with extra_required("remote"):
        return getattr(importlib.import_module(f"rapac_rl.remote.{_NAMES[name]}"), name)
