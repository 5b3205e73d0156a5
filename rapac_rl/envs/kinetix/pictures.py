"""Writes the documentation pictures: each level's start state, a contact sheet, and an expert episode.

Run ``python -m rapac_rl.cli.kinetix_pictures --out docs/images/kinetix`` for the
levels, and add ``--demos data/demos/<level> --episode E`` to replay episode E of
recorded demonstrations into ``<level>_expert.gif`` and a strip of frames,
``<level>_expert.png``. The replay steps a fresh copy of the level with the episode's
executed actions (noise included), which reproduces it exactly.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from . import LEVELS
from .scene import load_scene

if TYPE_CHECKING:
    import numpy as np

# numpy, PIL, the simulator, the renderer and the demonstrations reader are imported where
# they are used, so that --help answers at once.


def write_level_pictures(out_dir: str | Path, size: int = 160) -> list[Path]:
    """Writes ``<level>.png`` (start state) for every level and ``levels.png``, a sheet."""
    from PIL import Image

    from .builder import plan_scene
    from .render import contact_sheet, render_scene

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    images = [render_scene(plan_scene(load_scene(level)), size=size) for level in LEVELS]
    paths = []
    for level, image in zip(LEVELS, images):
        paths.append(out / f"{level}.png")
        Image.fromarray(image).save(paths[-1], optimize=True)
    paths.append(out / "levels.png")
    Image.fromarray(contact_sheet(images, list(LEVELS))).save(paths[-1], optimize=True)
    return paths


def replay_frames(level: str, actions: np.ndarray, size: int = 160) -> tuple[list[np.ndarray], float]:
    """Frames [T + 1] of a fresh copy of ``level`` stepped with executed ``actions`` [T, 6],
    and the sparse reward of the last step (1: the episode ended in success)."""
    import numpy as np

    from .batch import SceneBatch
    from .render import render_scene

    sim = SceneBatch(level, num_envs=1)
    frames = [render_scene(sim.plan, sim.get_state()[0], size=size)]
    reward = 0.0
    for action in actions:
        reward = float(sim.step(action[None].astype(np.float64))[0])
        frames.append(render_scene(sim.plan, sim.get_state()[0], size=size))
    return frames, reward


def write_expert_episode(demos: str | Path, episode: int, out_dir: str | Path, size: int = 160,
                         strip_frames: int = 6) -> list[Path]:
    """Replays one recorded episode into ``<level>_expert.gif`` and ``<level>_expert.png`` (a strip)."""
    import numpy as np
    from PIL import Image

    from rapac_rl.data import load_demos

    from .render import contact_sheet

    data, meta = load_demos(demos)
    level = meta["level"]
    rows = data[data["episode"].reshape(-1) == episode]
    actions = rows["action"].numpy()
    if not len(actions):
        raise ValueError(f"episode {episode} is not in {demos} (it holds {meta['episodes']} episodes)")
    frames, reward = replay_frames(level, actions, size)
    recorded = float(rows["reward"][-1])
    if reward != recorded:
        raise RuntimeError(f"replaying episode {episode} of {level} ended with reward {reward}, "
                           f"the recording with {recorded}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gif, strip = out / f"{level}_expert.gif", out / f"{level}_expert.png"
    images = [Image.fromarray(f) for f in frames]
    images[0].save(gif, save_all=True, append_images=images[1:], duration=1000 // 30, loop=0, optimize=True)
    picks = np.linspace(0, len(frames) - 1, strip_frames).round().astype(int)
    labels = [f"step {i}" for i in picks]
    Image.fromarray(contact_sheet([frames[i] for i in picks], labels, columns=strip_frames)).save(strip, optimize=True)
    return [gif, strip]
