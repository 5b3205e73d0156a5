"""Small synthetic demonstrations in the on-disk format of :mod:`rapac_rl.data.demos`."""

from __future__ import annotations

import numpy as np

from rapac_rl.data.demos import add_chunk, new_metadata

OBS_DIM, ACTION_DIM = 5, 6


def synthetic_episode(rng: np.random.Generator, length: int, planned_offset: float = 0.0) -> dict[str, np.ndarray]:
    """A smooth trajectory whose actions follow its observations (a phase and its rate).

    ``planned_action`` is ``action + planned_offset`` (equal by default).
    """
    phase0, rate = rng.uniform(0, 2 * np.pi), rng.uniform(0.1, 0.3)
    phase = phase0 + rate * np.arange(length)
    obs = np.stack([np.sin(phase), np.cos(phase), np.full(length, rate), np.arange(length) / 50,
                    np.ones(length)], -1).astype(np.float32)
    action = np.zeros((length, ACTION_DIM), np.float32)
    action[:, 0], action[:, 1] = np.sin(phase + rate), np.cos(phase + 2 * rate)
    action[:, 4] = 0.5 + 0.5 * np.sin(phase)
    done = np.zeros(length, bool)
    done[-1] = True
    return {"observation": obs, "action": action, "planned_action": action + np.float32(planned_offset),
            "reward": done.astype(np.float32), "done": done, "success": done.copy()}


def write_synthetic_demos(folder, episodes: int = 6, level: str = "cartpole_thrust", seed: int = 0,
                          planned_offset: float = 0.0, failed: tuple[int, ...] = ()) -> str:
    """Writes ``episodes`` synthetic episodes of 20-40 steps in two chunks (those in ``failed`` end
    without success); returns the folder."""
    rng = np.random.default_rng(seed)
    meta = new_metadata(level=level, seed=seed, episodes=episodes, expert={"name": "synthetic"})
    recorded = {e: synthetic_episode(rng, int(rng.integers(20, 41)), planned_offset) for e in range(episodes)}
    for e in failed:
        recorded[e]["success"][:] = False
    half = episodes // 2
    meta = add_chunk(folder, meta, {e: recorded[e] for e in range(half)})
    add_chunk(folder, meta, {e: recorded[e] for e in range(half, episodes)})
    return str(folder)
