"""The committed artifacts: every checkpoint under pretrained/ and every record under demo_records/.

Prints a markdown table (path, size, what it is, and for a pathway the base it was trained
on, by content hash) and the total against the repository's 60 MB budget; exits non-zero
if the total is over it. ``docs/artifacts.md`` is this script's output:

    python scripts/artifacts.py > docs/artifacts.md
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = ("pretrained", "demo_records")
BUDGET_BYTES = 60 * 10**6


def artifact_paths(root: Path = ROOT) -> list[Path]:
    """Every committed artifact file, relative to ``root``, in a stable order."""
    return sorted(p.relative_to(root) for folder in FOLDERS for p in (root / folder).rglob("*")
                  if p.is_file() and p.suffix in (".pt", ".npz"))


def describe(path: Path, root: Path = ROOT) -> tuple[str, str]:
    """What the file is, and the first 12 hex digits of its own or its base's content hash."""
    if path.suffix == ".npz":
        return "demonstration record (seeds, actions, state digests)", ""
    import torch

    checkpoint = torch.load(root / path, map_location="cpu", weights_only=True)
    family = checkpoint["spec"].get("family", "flow") if checkpoint["kind"] == "base" else ""
    if checkpoint["kind"] == "base":
        role = "teacher base" if path.parent.name == "teacher" else "base"
        return f"{role} ({family})", checkpoint["hash"][:12]
    return f"{checkpoint['kind']} pathway, base {checkpoint['base']['hash'][:12]}", ""


def table(root: Path = ROOT) -> tuple[str, int]:
    paths = artifact_paths(root)
    total = sum((root / p).stat().st_size for p in paths)
    lines = ["| file | size | what | content hash |", "|---|---:|---|---|"]
    for path in paths:
        what, digest = describe(path, root)
        lines.append(f"| `{path.as_posix()}` | {(root / path).stat().st_size / 1e6:.2f} MB | {what} | {digest} |")
    lines.append(f"| **total** | **{total / 1e6:.2f} MB** | of the {BUDGET_BYTES / 1e6:.0f} MB budget | |")
    return "\n".join(lines), total


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args(argv)
    text, total = table()
    print("# Committed artifacts\n")
    print("Trained weights and demonstrations that later work needs are kept in git, so a fresh")
    print("checkout continues where work stopped. `pretrained/<task>/seed<s>/<method>/final.pt` are")
    print("exported checkpoints (weights only, `torch.load(weights_only=True)`; a pathway holds only")
    print("its own weights and names its base by content hash; `pretrained/<task>/teacher/final.pt` is the")
    print("base whose own episodes are the teacher's demonstrations, docs/kinetix_experts.md);")
    print("`demo_records/<family>/<task>.npz` (the expert's) and `demo_records/teacher/<family>/<task>.npz`")
    print("replay into the demonstrations (`python -m rapac_rl.demos ... --from-record`, or")
    print("`python -m rapac_rl.envs.robomimic.record ... --from-record`). Written by")
    print("`python scripts/artifacts.py > docs/artifacts.md`.\n")
    print(text)
    if total > BUDGET_BYTES:
        print(f"error: committed artifacts total {total / 1e6:.2f} MB, over the {BUDGET_BYTES / 1e6:.0f} MB budget",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
