"""Writes the documentation pictures: each level's start state and a contact sheet.

Run ``python -m rapac_rl.envs.kinetix.pictures --out docs/images/kinetix``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from PIL import Image

from . import LEVELS
from .builder import plan_scene
from .render import contact_sheet, render_scene
from .scene import load_scene


def write_level_pictures(out_dir: str | Path, size: int = 160) -> list[Path]:
    """Writes ``<level>.png`` (start state) for every level and ``levels.png``, a sheet."""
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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Render the start state of every level.")
    parser.add_argument("--out", default="docs/images/kinetix", help="output folder")
    parser.add_argument("--size", type=int, default=160, help="picture size in pixels")
    args = parser.parse_args(argv)
    for path in write_level_pictures(args.out, args.size):
        print(path)


if __name__ == "__main__":
    main()
