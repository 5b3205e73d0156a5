"""``python -m rapac_rl.cli.kinetix_levels``: regenerates the packaged Kinetix scenes from the reference
level files (:mod:`rapac_rl.envs.kinetix.importer`)."""

from __future__ import annotations

import argparse

from rapac_rl.envs.kinetix.importer import regenerate_scenes
from rapac_rl.envs.kinetix.scene import SCENE_DIR


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rapac_rl.cli.kinetix_levels",
                                     description="Regenerate the packaged Kinetix scene files.")
    parser.add_argument("source_dir", help="folder holding the 12 Kinetix level files")
    parser.add_argument("--out", default=str(SCENE_DIR), help="where to write the scenes")
    args = parser.parse_args(argv)
    for path in regenerate_scenes(args.source_dir, args.out):
        print(path)


if __name__ == "__main__":
    main()
