"""The pymunk port against the original Kinetix: the same actions in both, no action noise.

:func:`compare_level` runs action sequences from a level's start state in the port
(:class:`~.batch.SceneBatch`) and in the reference (:class:`~.reference.ReferenceKinetix`),
step by step, and measures how far every dynamic body drifts apart (centroid distance and
wrapped angle difference) and how and when each episode ends. Both simulators keep
stepping after an episode's end, so the drift is the physics' alone. The sequences
(:func:`action_sequences`): ``zero``; ``random``, uniform in [-1, 1] each step (seeded);
``held``, one action of +-1 entries (seeded signs) held for the whole sequence, which drives the
motors into their joint limits and keeps them there; ``recorded``, the actions the MPPI
expert's demonstrations executed (given by the caller).

Example:
    >>> from rapac_rl.envs.kinetix.reference import reference_available
    >>> if reference_available():
    ...     seqs = action_sequences("h17_unicycle", ["zero"], steps=10)
    ...     result = compare_level("h17_unicycle", seqs, marks=(5, 10))
    ...     assert sorted(result["zero"]["drift"]) == ["10", "5"]
"""

from __future__ import annotations

import numpy as np

from .batch import SceneBatch, body_poses
from .env import ACTION_DIM, MAX_STEPS, execute_action
from .reference import ReferenceKinetix

KINDS = ("zero", "random", "held", "recorded")
MARKS = (5, 25, 100, 256)


class ActionSequences(dict):
    """Sequence kind -> executed actions [K, T, 6] (clipped), plus ``lengths[kind]`` [K]:
    the steps each sequence has (a recorded episode is shorter than T; zeros pad it)."""

    def __init__(self) -> None:
        super().__init__()
        self.lengths: dict[str, np.ndarray] = {}


def action_sequences(level: str, kinds: list[str], steps: int = MAX_STEPS, count: int = 4,
                     seed: int = 0, recorded: list[np.ndarray] | None = None) -> ActionSequences:
    """The executed actions of each kind: 1 zero sequence, ``count`` random and ``count`` held ones
    (seeded by ``seed`` and the level) and, for ``recorded``, the given episodes' executed actions
    (each [steps, 6]; ``python -m rapac_rl.cli.kinetix_fidelity`` replays the records for them)."""
    unknown = set(kinds) - set(KINDS)
    if unknown:
        raise ValueError(f"unknown sequence kind(s) {sorted(unknown)}; expected some of {KINDS}")
    seqs = ActionSequences()
    for kind in kinds:
        if kind == "zero":
            seqs[kind] = np.zeros((1, steps, ACTION_DIM))
            seqs.lengths[kind] = np.array([steps])
        elif kind == "random":
            rng = np.random.default_rng([seed, sum(map(ord, level))])
            seqs[kind] = execute_action(rng.uniform(-1.0, 1.0, size=(count, steps, ACTION_DIM)))
            seqs.lengths[kind] = np.full(count, steps)
        elif kind == "held":
            rng = np.random.default_rng([seed, sum(map(ord, level)), 1])
            signs = rng.choice([-1.0, 1.0], size=(count, 1, ACTION_DIM))
            seqs[kind] = execute_action(np.repeat(signs, steps, axis=1))
            seqs.lengths[kind] = np.full(count, steps)
        else:
            if recorded is None:
                raise ValueError("the 'recorded' kind needs the recorded episodes' actions")
            episodes = recorded
            padded = np.zeros((len(episodes), steps, ACTION_DIM))
            for k, a in enumerate(episodes):
                padded[k, :min(len(a), steps)] = a[:steps]
            seqs[kind] = padded
            seqs.lengths[kind] = np.array([min(len(a), steps) for a in episodes])
    return seqs


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _end(step: int | None, reward: float, steps: int) -> list:
    if step is None:
        return [steps, "running"] if steps < MAX_STEPS else [MAX_STEPS, "timeout"]
    return [step, "success" if reward > 0 else "death" if reward < 0 else "timeout"]


def simulate(level: str, actions: np.ndarray, reference: ReferenceKinetix | None = None,
             port: type[SceneBatch] = SceneBatch) -> dict:
    """Runs ``actions`` [N, T, 6] in the port (``port``: :class:`~.batch.SceneBatch` or a
    variant of it to measure) and in the reference from the start state.

    Returns ``position`` {"port", "reference"} [N, T + 1, S, 2], ``angle`` [N, T + 1, S] (of
    the dynamic scene bodies, ``dynamic`` their scene indices) and ``end``
    {"port", "reference"}: per sequence ``[step, kind]``, kind one of success, death,
    timeout (or ``running`` if neither ended within T < 256 steps). ``reference`` reuses a
    worker (it is switched to ``level``); otherwise one is started and closed.
    """
    n, steps = actions.shape[:2]
    own = reference is None
    ref = ReferenceKinetix(level, n) if own else reference
    try:
        if not own:
            if ref.num_envs != n:
                raise ValueError(f"the reference worker has {ref.num_envs} copies, the actions {n} sequences")
            ref.load(level)
        sim = port(level, n)
        dynamic = sim.plan.dynamic_shapes
        poses = body_poses(sim.plan, sim.get_state())
        port_pos, port_ang = [poses["position"][:, dynamic]], [poses["angle"][:, dynamic]]
        ref_pos, ref_ang = [ref.start["position"][:, dynamic]], [ref.start["rotation"][:, dynamic]]
        port_end, ref_end = [None] * n, [None] * n
        for t in range(1, steps + 1):
            reward = sim.step(actions[:, t - 1])
            out = ref.step(actions[:, t - 1])
            poses = body_poses(sim.plan, sim.get_state())
            port_pos.append(poses["position"][:, dynamic])
            port_ang.append(poses["angle"][:, dynamic])
            ref_pos.append(out["position"][:, dynamic])
            ref_ang.append(out["rotation"][:, dynamic])
            for i in range(n):
                if port_end[i] is None and (reward[i] != 0 or t == MAX_STEPS):
                    port_end[i] = _end(t, reward[i], steps)
                if ref_end[i] is None and out["done"][i]:
                    ref_end[i] = _end(t, out["reward"][i], steps)
        fill = [_end(None, 0.0, steps)]
        return {"dynamic": dynamic,
                "position": {"port": np.stack(port_pos, 1), "reference": np.stack(ref_pos, 1)},
                "angle": {"port": np.stack(port_ang, 1), "reference": np.stack(ref_ang, 1)},
                "end": {"port": [e or fill[0] for e in port_end], "reference": [e or fill[0] for e in ref_end]}}
    finally:
        if own:
            ref.close()


def drift(run: dict, lengths: np.ndarray, marks: tuple[int, ...]) -> dict[str, dict[str, float]]:
    """Per mark t: max and mean over bodies and sequences of the position drift (m) and the
    angle drift (rad) after t steps; sequences shorter than t are left out (None if none is long enough)."""
    pos = np.linalg.norm(run["position"]["port"] - run["position"]["reference"], axis=-1)
    ang = np.abs(_wrap(run["angle"]["port"] - run["angle"]["reference"]))
    table = {}
    for t in marks:
        keep = lengths >= t
        if t >= pos.shape[1] or not keep.any():
            table[str(t)] = None
            continue
        p, a = pos[keep, t], ang[keep, t]
        table[str(t)] = {"position_max": float(p.max()), "position_mean": float(p.mean()),
                         "angle_max": float(a.max()), "angle_mean": float(a.mean())}
    return table


def compare_level(level: str, seqs: ActionSequences, marks: tuple[int, ...] = MARKS,
                  reference: ReferenceKinetix | None = None, port: type[SceneBatch] = SceneBatch) -> dict:
    """The fidelity record of one level: per sequence kind, the drift at ``marks``, each
    sequence's end in both simulators and how many ends agree (same kind at the same step).

    All kinds run together, as one batch of sequences, in ``port`` (see :func:`simulate`).
    """
    kinds = list(seqs)
    actions = np.concatenate([seqs[k] for k in kinds])
    run = simulate(level, actions, reference, port)
    out, first = {}, 0
    for kind in kinds:
        rows = slice(first, first + len(seqs[kind]))
        first = rows.stop
        part = {key: {side: run[key][side][rows] for side in ("port", "reference")}
                for key in ("position", "angle")}
        ends = [{"port": p, "reference": r} for p, r in zip(run["end"]["port"][rows], run["end"]["reference"][rows])]
        out[kind] = {"sequences": len(seqs[kind]), "drift": drift(part, seqs.lengths[kind], marks),
                     "ends": ends, "same_end": sum(e["port"] == e["reference"] for e in ends),
                     "same_end_kind": sum(e["port"][1] == e["reference"][1] for e in ends)}
    return out


__all__ = ["KINDS", "MARKS", "ActionSequences", "action_sequences", "simulate",
           "drift", "compare_level"]
