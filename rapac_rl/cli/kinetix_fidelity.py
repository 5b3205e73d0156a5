"""``python -m rapac_rl.cli.kinetix_fidelity``: the pymunk port against the original Kinetix.

Runs the same action sequences (zero, random, held, recorded) from each level's start state,
without action noise, in the port and in the original JAX Kinetix (a subprocess of the
reference venv, see :mod:`rapac_rl.envs.kinetix.reference`; make it with
``scripts/kinetix_reference_setup.sh``), and writes ``<out>/<tag>.json`` and a readable
``<out>/<tag>.txt`` (atomically, after every level): the body drift at a few step marks
and each episode's end in both. The recorded sequences are the executed actions of the
first demonstrations of ``demo_records/kinetix/<level>.npz``, replayed in the port with
their action noise; the record says whether that replay still ends as recorded.

Example (from a shell):
    python -m rapac_rl.cli.kinetix_fidelity --levels h17_unicycle --tag smoke --out /tmp/fidelity
"""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path

import numpy as np

from rapac_rl.arguments import ArgumentParser, fail, positive_int
from rapac_rl.atomic_files import atomic_write, write_json_atomic

RECORDS = Path("demo_records/kinetix")
KINDS = ("zero", "random", "held", "recorded")  # rapac_rl.envs.kinetix.fidelity's, without loading pymunk for --help
MARKS = (5, 25, 100, 256)


def _levels() -> tuple[str, ...]:
    from rapac_rl.envs.kinetix import LEVELS

    return LEVELS


def parse_args(argv: list[str] | None = None):
    levels = _levels()
    parser = ArgumentParser(prog="python -m rapac_rl.cli.kinetix_fidelity",
                            description="Body drift and episode ends of the pymunk port against the original "
                                        "Kinetix under the same actions, no action noise.")
    parser.add_argument("--levels", nargs="+", default=list(levels), metavar="LEVEL", choices=levels,
                        help=f"levels, space-separated, of: {' '.join(levels)} (default: all 12)")
    parser.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS,
                        help="action sequences: zero; random (uniform in [-1, 1] each step, thrusters "
                             "clipped to [0, 1]); held (one action of +-1 entries, random signs, held "
                             "throughout); recorded (the demonstrations' executed actions) (default: all)")
    parser.add_argument("--sequences", type=positive_int, default=4,
                        help="random and held sequences and recorded episodes per level, >= 1 (default: 4)")
    parser.add_argument("--steps", type=positive_int, default=256,
                        help="control steps per sequence, 1..256 (default: 256)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random sequences (default: 0)")
    parser.add_argument("--marks", nargs="+", type=positive_int, default=list(MARKS),
                        help="steps at which the drift is reported (default: 5 25 100 256)")
    parser.add_argument("--records", type=Path, default=RECORDS,
                        help=f"folder of the action records <level>.npz (default: {RECORDS})")
    parser.add_argument("--out", type=Path, default=Path("results/kinetix_fidelity"),
                        help="folder for <tag>.json and <tag>.txt (default: results/kinetix_fidelity)")
    parser.add_argument("--tag", default="fidelity", help="name of the result files (default: fidelity)")
    parser.add_argument("--replay", action="store_true",
                        help="only replay the first --sequences episodes of each level's action record in the "
                             "port and count those that still end as recorded (no reference needed)")
    args = parser.parse_args(argv)
    if args.steps > 256:
        parser.error(f"--steps {args.steps}: an episode has at most 256 steps")
    if any(m > args.steps for m in args.marks):
        parser.error(f"--marks {' '.join(map(str, args.marks))}: every mark must be <= --steps {args.steps}")
    if not args.tag or "/" in args.tag:
        parser.error(f"--tag {args.tag!r}: need a plain file name")
    if "recorded" in args.kinds or args.replay:
        missing = [lv for lv in args.levels if not (args.records / f"{lv}.npz").exists()]
        if missing:
            parser.error(f"--records {args.records}: no action record for {' '.join(missing)}")
    return args


def recorded_actions(record: Path, episodes: int) -> tuple[list[np.ndarray], list[dict]]:
    """The executed actions of a record's first ``episodes`` episodes, replayed in the port.

    Each episode runs with its seed's action noise, as ``python -m rapac_rl.demos
    --from-record`` replays it. Returns the applied actions [steps, 6] of each and, per
    episode, the end the record states against the one the replay reached.
    """
    from rapac_rl.data.demo_records import load_record
    from rapac_rl.envs.kinetix import KinetixEnv
    from rapac_rl.experts.episodes import episode_seed

    planned, meta = load_record(record)
    env = KinetixEnv(meta["level"], 1, action_noise=meta["action_noise"], max_steps=meta["max_steps"])
    actions, replays = [], []
    for e in sorted(planned)[:episodes]:
        noise = np.random.default_rng(episode_seed(meta["seed"], e))  # as env.set_seed seeds it
        env.reset_copies()
        applied, end = [], [len(planned[e]), "running"]
        for t, a in enumerate(planned[e], start=1):
            out = env.step_copies(a[None], noise)
            applied.append(out.applied_action[0].astype(np.float64))
            if out.terminated[0] or out.truncated[0]:
                end = [t, "success" if out.success[0] else "death" if out.terminated[0] else "timeout"]
                break
        actions.append(np.asarray(applied))
        stated = [int(meta["episode_steps"][str(e)]), "success" if meta["episode_success"][str(e)] else "failure"]
        replays.append({"episode": e, "record": stated, "port_replay": end})
    return actions, replays


def _cell(entry: dict | None, key: str) -> str:
    return "-" if entry is None else f"{entry[key + '_max']:.3f}/{entry[key + '_mean']:.3f}"


def table(results: dict) -> str:
    """The readable table of a results dict (what ``<tag>.txt`` holds)."""
    marks = results["marks"]
    lines = [f"$ {results['command']}",
             "position drift (m) and angle drift (rad), max/mean over dynamic bodies and sequences, "
             "after t control steps; ends as step+kind (S success, D death, T timeout), port | reference", ""]
    head = f"{'level':18} {'kind':8} " + " ".join(f"{'pos@' + str(t):>11}" for t in marks) + " " + \
        " ".join(f"{'ang@' + str(t):>11}" for t in marks) + "  same end  ends (port | reference)"
    lines.append(head)
    letter = {"success": "S", "death": "D", "timeout": "T", "running": "R"}
    for level, kinds in results["levels"].items():
        for kind, r in kinds.items():
            if kind == "record_replay":
                continue
            ends = ", ".join(f"{e['port'][0]}{letter[e['port'][1]]}|{e['reference'][0]}{letter[e['reference'][1]]}"
                             for e in r["ends"])
            row = f"{level:18} {kind:8} " + " ".join(f"{_cell(r['drift'][str(t)], 'position'):>11}" for t in marks) + \
                " " + " ".join(f"{_cell(r['drift'][str(t)], 'angle'):>11}" for t in marks) + \
                f"  {r['same_end']}/{r['sequences']:<6}  {ends}"
            lines.append(row)
    replays = [(lv, x) for lv, k in results["levels"].items() for x in k.get("record_replay", [])]
    if replays:
        lines += ["", "recorded demonstrations replayed in the port (record | replay):"]
        for level in dict(replays):
            cells = [f"ep{x['episode']} {x['record'][0]}{x['record'][1][0].upper()}|"
                     f"{x['port_replay'][0]}{letter[x['port_replay'][1]]}" for lv, x in replays if lv == level]
            lines.append(f"  {level:18} " + ", ".join(cells))
    return "\n".join(lines) + "\n"


def replay_table(results: dict) -> str:
    """The readable table of a ``--replay`` results dict."""
    lines = [f"$ {results['command']}", "recorded demonstrations replayed in the port: episodes that end as "
             "recorded (same length and outcome)", ""]
    for level, r in results["levels"].items():
        changed = ", ".join(f"ep{c['episode']} {c['record'][0]}{c['record'][1][0].upper()}->"
                            f"{c['port_replay'][0]}{c['port_replay'][1][0].upper()}" for c in r["changed"][:6])
        more = f" (+{len(r['changed']) - 6} more)" if len(r["changed"]) > 6 else ""
        lines.append(f"{level:18} {r['as_recorded']:>4}/{r['episodes']:<4} {changed}{more}")
    return "\n".join(lines) + "\n"


def replay(args) -> dict:
    """Replays each level's recorded episodes in the port (``--replay``); returns the results."""
    command = "python -m rapac_rl.cli.kinetix_fidelity " + shlex.join(args.argv)
    results = {"command": command, "levels": {}}
    for level in args.levels:
        _, replays = recorded_actions(args.records / f"{level}.npz", args.sequences)
        same = [r["record"][0] == r["port_replay"][0]
                and (r["record"][1] == "success") == (r["port_replay"][1] == "success") for r in replays]
        results["levels"][level] = {"episodes": len(replays), "as_recorded": sum(same),
                                    "changed": [r for r, ok in zip(replays, same) if not ok]}
        write_results(args.out, args.tag, results, replay_table)
        print(f"{level}: {sum(same)}/{len(replays)} as recorded", flush=True)
    return results


def write_results(out: Path, tag: str, results: dict, render=table) -> None:
    """``out/<tag>.json`` and its readable ``out/<tag>.txt`` (``render(results)``), each written atomically."""
    write_json_atomic(out / f"{tag}.json", results)
    with atomic_write(out / f"{tag}.txt") as tmp:
        tmp.write_text(render(results))


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    args.argv = sys.argv[1:] if argv is None else argv
    if args.replay:
        print(replay_table(replay(args)))
        return
    from rapac_rl.envs.kinetix.fidelity import action_sequences, compare_level
    from rapac_rl.envs.kinetix.reference import ReferenceError, ReferenceKinetix

    command = "python -m rapac_rl.cli.kinetix_fidelity " + shlex.join(args.argv)
    results = {"command": command, "marks": args.marks, "levels": {}}
    count = sum({"zero": 1}.get(k, args.sequences) for k in args.kinds)
    try:
        with ReferenceKinetix(args.levels[0], count) as reference:
            for level in args.levels:
                recorded, replays = None, None
                if "recorded" in args.kinds:
                    recorded, replays = recorded_actions(args.records / f"{level}.npz", args.sequences)
                seqs = action_sequences(level, args.kinds, args.steps, args.sequences, args.seed, recorded)
                if sum(len(s) for s in seqs.values()) != count:
                    raise fail(f"{args.records / (level + '.npz')}: fewer than {args.sequences} recorded episodes")
                results["levels"][level] = compare_level(level, seqs, tuple(args.marks), reference)
                if replays is not None:
                    results["levels"][level]["record_replay"] = replays
                write_results(args.out, args.tag, results)
                print(f"{level}: done", flush=True)
    except ReferenceError as error:
        raise fail(str(error)) from None
    print(table(results))


if __name__ == "__main__":
    main()
