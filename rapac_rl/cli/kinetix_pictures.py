"""``python -m rapac_rl.cli.kinetix_pictures``: the documentation pictures of the Kinetix levels
(:mod:`rapac_rl.envs.kinetix.pictures`): each level's start state, or a replayed expert episode."""

from __future__ import annotations

import argparse

from rapac_rl.envs.kinetix.pictures import write_expert_episode, write_level_pictures


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rapac_rl.cli.kinetix_pictures",
                                     description="Render the start state of every level, or replay an expert episode.")
    parser.add_argument("--out", default="docs/images/kinetix", help="output folder")
    parser.add_argument("--size", type=int, default=160, help="picture size in pixels")
    parser.add_argument("--demos", help="a demonstrations folder (python -m rapac_rl.demos): replay one of its episodes")
    parser.add_argument("--episode", type=int, default=0, help="which episode of --demos (default: 0)")
    args = parser.parse_args(argv)
    paths = (write_expert_episode(args.demos, args.episode, args.out, args.size) if args.demos
             else write_level_pictures(args.out, args.size))
    for path in paths:
        print(path)


if __name__ == "__main__":
    main()
