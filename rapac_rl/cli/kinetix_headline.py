"""Issue 19's headline: the 12 Kinetix levels at the paper's protocol, each from its recipe's results, and its targets.

Each level's cells are read from the results folder of whose demonstrations its bases clone
(the profile's ``demonstrator``: ``scripts/kinetix_protocol3.sh`` writes the expert's into
``results/kinetix_protocol3``, ``scripts/kinetix_teacher.sh`` the teacher's into
``results/kinetix_teacher``), at the profile's chunking, action noise and noise scale, the
current protocol and ``--episodes`` per cell. Nothing is run: levels or seeds without cells are
shown as missing. A seed's cells are those of its committed base
(``PRETRAINED/kinetix_<level>/seed<s>/base/final.pt``) where it is there, else of the base whose
cells were written last; seed 0's base is always committed, so seed 0's cells without one are of
a set retired to git history and are left out.

Example (from a shell):
    python -m rapac_rl.cli.kinetix_headline
    python -m rapac_rl.cli.kinetix_headline --levels grasp_easy catapult --episodes 100

A cell is ``mean [se]``: the mean over the seeds of each seed's success rate, and its standard
error, the binomial one over all the cell's episodes combined with the spread between seeds
(``sqrt(se_binomial^2 + std^2 / seeds)``).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path

from rapac_rl.arguments import ArgumentParser, positive_int

PROG = "python -m rapac_rl.cli.kinetix_headline"
RESULTS = {"expert": "results/kinetix_protocol3", "teacher": "results/kinetix_teacher"}
"""Where each recipe's script writes its cells."""
METHODS = {"naive": "Naive", "rtc": "RTC", "a2c2": "A2C2", "rapac": "RAPAC-DP", "rapac-bypass": "bypass",
           "rapac-bypass-d0": "bypass at d=0"}
COLUMNS = (("naive", 0), ("naive", 4), ("rtc", 4), ("a2c2", 4), ("rapac", 0), ("rapac", 4), ("rapac-bypass", 0),
           ("rapac-bypass", 4))
SEEDS_WANTED = 3


@dataclass(frozen=True)
class Cell:
    """One (level, method, delay) over the seeds that have it."""

    mean: float
    se: float
    seeds: int


def base_hash(record: dict) -> str | None:
    """The SHA-256 of the base a record's policy ran on (None for a checkpoint-free method)."""
    return next((h for path, h in record["checkpoints"].items() if path.endswith("base/final.pt")), None)


def level_records(records: list[dict], task: str, episodes: int, pretrained: Path,
                  protocol: int | None = None) -> tuple[list[dict], list[str]]:
    """``task``'s headline records, one base per seed, and notes on the cells left out.

    A record counts if its protocol gives ``task`` the numbers of ``protocol`` (default: the current).
    """
    from rapac_rl.policies.checkpoint import file_hash
    from rapac_rl.profiles import profile
    from rapac_rl.results import PROTOCOL, same_numbers

    p = profile(task)
    protocol = PROTOCOL if protocol is None else protocol
    wanted = {"task": task, "episodes": episodes, "horizon": p.horizon, "execute": p.execute,
              "action_noise": p.action_noise, "noise_scale": p.noise_scale, "sampler": None,
              "estimator": None, "remote": None}
    rows = [r for r in records
            if r["method"] in METHODS and r["delay"] in p.delays and all(r.get(k) == v for k, v in wanted.items())
            and "protocol" in r and same_numbers(task, r["protocol"], protocol)]
    chosen, notes = [], []
    for seed in sorted({r["seed"] for r in rows}):
        of_seed = [r for r in rows if r["seed"] == seed]
        bases = list(dict.fromkeys(reversed([base_hash(r) for r in of_seed])))  # the last written first
        committed = pretrained / f"kinetix_{task.partition('/')[2]}" / f"seed{seed}" / "base" / "final.pt"
        if committed.exists():
            base = file_hash(committed)
            if base not in bases:
                notes.append(f"seed {seed}: no cells of its committed base {committed} yet")
        elif seed == 0:
            notes.append(f"seed 0's cells are left out: its base is not committed ({committed}), so they are of a "
                         "retired set")
            continue
        else:
            base = bases[0]
        if len(bases) > 1:
            notes.append(f"seed {seed} has cells of {len(bases)} bases: shown, "
                         + ("the committed one" if committed.exists() else "the one written last"))
        chosen += [r for r in of_seed if base_hash(r) == base]
    return chosen, notes


def summarize_level(records: list[dict]) -> dict[tuple[str, int], Cell]:
    """Per (method, delay): :func:`~rapac_rl.results.summarize`'s mean over seeds, with its binomial
    standard error combined with the spread between seeds."""
    from rapac_rl.results import summarize

    return {(m, d): Cell(s["mean"], math.sqrt(s["se"] ** 2 + s["std"] ** 2 / s["seeds"]), s["seeds"])
            for (_, m, d), s in summarize(records).items()} if records else {}


def targets(levels: dict[str, dict[tuple[str, int], Cell]], rapac: str = "rapac") -> list[tuple[str, bool | None, str]]:
    """Issue 19's targets, with ``rapac`` as RAPAC-DP: (what, met (None: open, as not every level has
    the cells yet), the measured figures)."""
    names = list(levels)
    if rapac != "rapac":
        levels = {t: {("rapac", d) if m == rapac else (m, d): c for (m, d), c in cells.items() if m != "rapac"}
                  for t, cells in levels.items()}
    complete = [t for t in names if all(k in levels[t] for k in (("naive", 0), ("rapac", 0), ("rapac", 4)))]
    whole = len(complete) == len(names)
    naive0 = statistics.fmean(levels[t][("naive", 0)].mean for t in complete) if complete else float("nan")
    rapac4 = statistics.fmean(levels[t][("rapac", 4)].mean for t in complete) if complete else float("nan")
    below = [t for t in complete
             if levels[t][("rapac", 0)].mean < levels[t][("naive", 0)].mean
             - max(levels[t][("rapac", 0)].se, levels[t][("naive", 0)].se)]
    lost = [t for t in complete if levels[t][("naive", 0)].mean > 0.5
            and levels[t][("rapac", 4)].mean < 0.8 * levels[t][("rapac", 0)].mean]
    seeds = {t: min((c.seeds for c in levels[t].values()), default=0) for t in names}
    short = [f"{t.partition('/')[2]} ({seeds[t]})" for t in names if seeds[t] < SEEDS_WANTED]
    over = f"over {len(complete)} of {len(names)} levels"

    def met(ok: bool) -> bool | None:
        """A per-level target fails as soon as one level fails it; a mean over levels waits for all of them."""
        return ok if whole else (False if complete and not ok else None)

    return [
        ("Naive d=0 mean >= 0.80", naive0 >= 0.80 if whole else None, f"{naive0:.3f} {over}"),
        ("RAPAC-DP d=4 mean >= 0.90 x Naive d=0 mean", rapac4 >= 0.9 * naive0 if whole else None,
         f"{rapac4:.3f} against {0.9 * naive0:.3f} {over}"),
        ("RAPAC-DP >= Naive at d=0 within one SE on every level", met(not below),
         "below on: " + (", ".join(t.partition("/")[2] for t in below) or "none")),
        ("RAPAC-DP keeps >= 80% of d=0 at d=4 where Naive d=0 > 0.5", met(not lost),
         "less on: " + (", ".join(t.partition("/")[2] for t in lost) or "none")),
        (f"{SEEDS_WANTED} training seeds on every level", not short, "fewer on: " + (", ".join(short) or "none")),
    ]


def format_headline(levels: dict[str, dict[tuple[str, int], Cell]], recipes: dict[str, str],
                    rapac: str = "rapac") -> str:
    """The markdown table of the levels (and their equal-weight mean over the levels with the cell), then the
    targets with ``rapac`` as RAPAC-DP."""
    header = ["level", "demonstrations", "seeds", *(f"{METHODS[m]} d={d}" for m, d in COLUMNS)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for task, cells in levels.items():
        counts = sorted({c.seeds for c in cells.values()}) or [0]
        seeds = str(counts[0]) if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"  # a seed still being evaluated
        shown = [f"{cells[k].mean:.2f} [{cells[k].se:.3f}]" if k in cells else "-" for k in COLUMNS]
        lines.append(f"| {task.partition('/')[2]} | {recipes[task]} | {seeds} | " + " | ".join(shown) + " |")
    means = []
    for key in COLUMNS:
        have = [cells[key].mean for cells in levels.values() if key in cells]
        means.append(f"{statistics.fmean(have):.3f} ({len(have)})" if have else "-")
    lines.append("| mean (levels) | | | " + " | ".join(means) + " |")
    lines.append("")
    mark = {True: "met", False: "NOT met", None: "open"}
    lines.append(f"targets, with {rapac} as RAPAC-DP:")
    lines += [f"- {what}: {mark[ok]} ({figures})" for what, ok, figures in targets(levels, rapac)]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    from rapac_rl.envs import list_envs
    from rapac_rl.results import PROTOCOL

    levels = [t.partition("/")[2] for t in list_envs() if t.startswith("kinetix/")]
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                            formatter_class=argparse.RawDescriptionHelpFormatter,
                            epilog="\n\n".join(__doc__.split("\n\n")[1:]))
    parser.add_argument("--levels", nargs="+", default=levels, choices=levels, metavar="LEVEL",
                        help=f"Kinetix levels, space-separated (default: all {len(levels)})")
    parser.add_argument("--episodes", type=positive_int, default=100, help="episodes per cell (default: 100)")
    for recipe, folder in RESULTS.items():
        parser.add_argument(f"--{recipe}-results", type=Path, default=Path(folder), metavar="DIR",
                            help=f"the cells of the levels on the {recipe}'s demonstrations (default: {folder})")
    parser.add_argument("--rapac", choices=[m for m in METHODS if m.startswith("rapac")], default="rapac",
                        help="the method the targets take as RAPAC-DP: rapac, rapac-bypass (the frozen base "
                             "where nothing is pending) or rapac-bypass-d0 (the frozen base where the link's "
                             "delay is 0), the measured options (default: rapac)")
    parser.add_argument("--pretrained", type=Path, default=Path("pretrained"),
                        help="the committed checkpoints, which pick a seed's base (default: pretrained)")
    parser.add_argument("--protocol", type=protocol_version, default=None,
                        help="show the cells whose numbers are those of this evaluation protocol, 3.."
                             f"{PROTOCOL} (default: the current, {PROTOCOL}); 3 is the port before fix 5, "
                             "the motors' fade, 4 before fix 6, the thrust, 5 before fixes 7 and 8, the start "
                             "gaps and the motors' axial mass (docs/kinetix.md)")
    return parser


def protocol_version(text: str) -> int:
    """``--protocol``'s value: a protocol of the fixed port, 3 to the current."""
    from rapac_rl.results import PROTOCOL

    if not text.isdigit() or not 3 <= int(text) <= PROTOCOL:
        raise argparse.ArgumentTypeError(f"{text!r} is not a protocol of the fixed Kinetix port, 3..{PROTOCOL}")
    return int(text)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from rapac_rl.profiles import KINETIX

    stores: dict[Path, list[dict]] = {}
    levels, recipes, notes = {}, {}, []
    for level in args.levels:
        task = f"kinetix/{level}"
        recipes[task] = KINETIX.demonstrator_for(task)
        folder = getattr(args, f"{recipes[task]}_results")
        if folder not in stores:
            path = folder / "results.json"
            stores[folder] = json.loads(path.read_text()) if path.exists() else []
        records, level_notes = level_records(stores[folder], task, args.episodes, args.pretrained, args.protocol)
        levels[task] = summarize_level(records)
        notes += [f"{level} ({folder}): {note}" for note in level_notes]
    print(format_headline(levels, recipes, args.rapac))
    if notes:
        print()
    for note in notes:
        print(f"note: {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
