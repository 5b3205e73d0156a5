"""What each method's chunks do at the switch to a new chunk, offline, on the demonstrations' states.

    python scripts/pathway_fit.py --demos data/robomimic/can.hdf5 --checkpoints pretrained/robomimic_can/seed0 \\
        --methods rapac,rapac-lora,rapac-target --samples 2048

Windows of the demonstrations: a step ``t``, a delay ``d`` uniform in ``0..d_max`` and the
request before it at ``s = t - K`` (both in one episode, and ``t + d_max + H`` inside it).
Every method samples its chunks from the same initial noise, and two things are measured,
in the base's normalized action units:

- **fit**: from ``o_t`` and the expert's pending actions ``a_t .. a_{t+d-1}`` (the pathways'
  training samples, :mod:`rapac_rl.data.samples`), the mean squared error of the K actions
  the method would execute from the response on against the expert's ``a_{t+d} .. a_{t+d+K-1}``:
  entries ``d .. d+K-1`` of a request-aligned chunk (the base, i.e. Naive, and ``rapac-lora``),
  entries ``0 .. K-1`` of a response-aligned one (``rapac``, ``rapac-target``, ``rapac-delay``);
- **switch**: as in a rollout, the pending actions of the request at ``t`` are the method's
  own: the last ``d`` of the K actions its chunk from ``o_s`` executes (that chunk told the
  expert's ``a_s .. a_{s+d-1}``). The squared jump from the last action executed before the
  response (the last pending one; at ``d = 0`` the previous chunk's last) to the first
  executed from the new chunk, against the expert's own step ``a_{t+d} - a_{t+d-1}``;
- **mismatch** (request-aligned methods, ``d >= 1``): the squared difference between what the
  new chunk's first ``d`` entries assume runs during the delay and the pending actions that
  do run: the error a request-aligned chunk starts its executed part with. A
  response-aligned chunk is told them instead.

A method can fit the expert no better than the shifted base chunk and still switch more
smoothly: the fit reads the expert's pending actions, the switch the method's own.
``--out`` also writes the numbers as JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from tensordict import TensorDict

from rapac_rl.atomic_files import atomic_write
from rapac_rl.data.samples import delay_conditioned, history_index
from rapac_rl.data.task_demos import load_task_demos
from rapac_rl.methods import load_actor
from rapac_rl.profiles import profile


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python scripts/pathway_fit.py", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("--demos", required=True, help="the demonstrations the checkpoints were trained on")
    parser.add_argument("--checkpoints", required=True, type=Path,
                        help="a seed folder: <method>/final.pt beside base/final.pt")
    parser.add_argument("--methods", default="rapac", help="comma-separated trained chunk methods (default: %(default)s)")
    parser.add_argument("--samples", type=int, default=2048, help="windows, >= 1 (default: %(default)s)")
    parser.add_argument("--noise-scale", type=float, default=None,
                        help="scale of the initial noise (default: the task family's)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the windows, delays and noise (default: %(default)s)")
    parser.add_argument("--batch", type=int, default=512, help="windows per sampling call (default: %(default)s)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=None, help="also write the numbers to this JSON file")
    return parser


def executed(chunk: torch.Tensor, delay: torch.Tensor, execute: int, alignment: str) -> torch.Tensor:
    """The ``execute`` entries of ``chunk`` ``[B, H, A]`` the executor runs from the response on."""
    start = delay if alignment == "request" else torch.zeros_like(delay)
    index = start.unsqueeze(-1) + torch.arange(execute)
    return chunk.gather(1, index.unsqueeze(-1).expand(*index.shape, chunk.shape[-1]))


def window_starts(episode: torch.Tensor, before: int, after: int) -> torch.Tensor:
    """Steps ``t`` with ``t - before`` and ``t + after - 1`` in ``t``'s episode (episodes contiguous)."""
    steps, last = torch.arange(episode.numel()), episode.numel() - 1
    first_in = episode[(steps - before).clamp(min=0)] == episode
    last_in = episode[(steps + after - 1).clamp(max=last)] == episode
    return steps[(steps >= before) & (steps + after - 1 <= last) & first_in & last_in]


class Windows:
    """Normalized observations and action windows of the demonstrations for a method's base."""

    def __init__(self, demos: TensorDict, policy, execute: int, max_delay: int, generator: torch.Generator):
        self.execute, self.max_delay, self.horizon, self.generator = execute, max_delay, policy.config.horizon, generator
        episode = demos.get("episode")
        obs = demos.get("observation")
        if policy.obs_horizon > 1:
            obs = obs[history_index(episode, policy.obs_horizon)]
        self.obs, self.actions = policy.obs_norm.normalize(obs), policy.action_norm.normalize(demos.get("action"))
        self.length = execute + max_delay + self.horizon
        self.starts = window_starts(episode, execute, max_delay + self.horizon)
        if self.starts.numel() == 0:
            raise SystemExit(f"error: no episode of these demonstrations is longer than {self.length} steps")

    def sample(self, n: int) -> dict[str, torch.Tensor]:
        t = self.starts[torch.randint(self.starts.numel(), (n,), generator=self.generator)]
        s = t - self.execute
        delay = torch.randint(self.max_delay + 1, (n,), generator=self.generator)
        actions = self.actions[s.unsqueeze(-1) + torch.arange(self.length)]  # a_s .. a_{t+d_max+H-1}
        pad = torch.zeros(actions.shape[:2], dtype=torch.bool)
        now = delay_conditioned(actions[:, self.execute:], pad[:, self.execute:], delay, self.horizon, self.max_delay)
        before = delay_conditioned(actions, pad, delay, self.horizon, self.max_delay)
        return {"obs_t": self.obs[t], "obs_s": self.obs[s], "delay": delay, "target": now["target"],
                "pending_t": now["pending"], "pending_s": before["pending"], "mask": now["mask"],
                "expert_step": now["target"][:, 0] - actions[torch.arange(n), self.execute + delay - 1]}


def chunk(actor, obs: torch.Tensor, noise: torch.Tensor, pending: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The actor's normalized chunk, told the normalized pending actions."""
    norm = actor.policy.action_norm
    td = TensorDict(pending={"actions": norm.denormalize(pending), "mask": mask}, batch_size=obs.shape[:1])
    with torch.no_grad():
        return actor.generate(obs, noise, td)


def measure(actor, w: dict[str, torch.Tensor], noise: torch.Tensor, execute: int) -> dict[str, torch.Tensor]:
    """Per window: the fit's squared error over the executed actions, the squared jump at the switch and
    (request-aligned actors) the mismatch."""
    delay, mask = w["delay"], w["mask"]
    fit = executed(chunk(actor, w["obs_t"], noise[0], w["pending_t"], mask), delay, execute, actor.alignment)
    previous = executed(chunk(actor, w["obs_s"], noise[1], w["pending_s"], mask), delay, execute, actor.alignment)
    slots = mask.shape[-1]
    # the last d of the K actions the previous chunk executes are pending at t (0 at d = 0: none)
    index = (execute - delay).unsqueeze(-1) + torch.arange(slots)
    own = previous.gather(1, index.clamp(max=execute - 1).unsqueeze(-1).expand(-1, -1, previous.shape[-1]))
    own = torch.where(mask.unsqueeze(-1), own, torch.zeros_like(own))
    new_chunk = chunk(actor, w["obs_t"], noise[2], own, mask)
    new = executed(new_chunk, delay, execute, actor.alignment)
    last = previous[torch.arange(delay.numel()), execute - 1]  # at d = 0 the previous chunk's last, else the last pending
    out = {"fit": ((fit - w["target"][:, :execute]) ** 2).mean((-1, -2)), "switch": ((new[:, 0] - last) ** 2).mean(-1)}
    if actor.alignment == "request":
        squared = ((new_chunk[:, :slots] - own) ** 2).mean(-1) * mask
        out["mismatch"] = squared.sum(-1) / mask.sum(-1).clamp(min=1)
    return out


def summary(values: torch.Tensor) -> dict[str, float]:
    return {"mean": values.mean().item(), "se": (values.std() / values.numel() ** 0.5).item()}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.samples < 1 or args.batch < 1:
        raise SystemExit(f"error: --samples and --batch must be >= 1, got {args.samples} and {args.batch}")
    torch.set_num_threads(args.threads)
    methods = [m for m in args.methods.split(",") if m]
    paths = {"naive": args.checkpoints / "base" / "final.pt"} | {m: args.checkpoints / m / "final.pt" for m in methods}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        raise SystemExit(f"error: no checkpoint at {', '.join(missing)}")
    demos, task = load_task_demos(args.demos)
    tasks = profile(task)
    scale = tasks.noise_scale if args.noise_scale is None else args.noise_scale
    actors = {m: load_actor(p, task=task, noise_scale=scale) for m, p in paths.items()}
    online = [m for m, actor in actors.items() if hasattr(actor, "correction")]
    if online:
        raise SystemExit(f"error: --methods {','.join(online)}: corrects every step from that step's observation, "
                         "so its chunk offline is the base's; only chunk methods are compared here")
    generator = torch.Generator().manual_seed(args.seed)
    windows = Windows(demos, actors["naive"].policy, tasks.execute, tasks.max_delay, generator)
    kept: dict[str, dict[str, list]] = {m: {"fit": [], "switch": []} | ({"mismatch": []} if a.alignment == "request" else {})
                                        for m, a in actors.items()}
    delays, expert = [], []
    for start in range(0, args.samples, args.batch):
        w = windows.sample(min(args.batch, args.samples - start))
        noise = scale * torch.randn((3, *w["target"].shape), generator=generator)
        delays.append(w["delay"])
        for method, actor in actors.items():
            out = measure(actor, w, noise, tasks.execute)
            for kind, values in kept[method].items():
                values.append(out[kind])
        expert.append((w["expert_step"] ** 2).mean(-1))
        print(f"{start + w['delay'].numel()}/{args.samples} windows", flush=True)
    delay, expert = torch.cat(delays), torch.cat(expert)
    rows = range(tasks.max_delay + 1)
    table = {m: {k: {d: summary(torch.cat(v)[delay == d]) for d in rows if k != "mismatch" or d > 0}
                 for k, v in kept[m].items()} for m in actors}
    table["expert"] = {"switch": {d: summary(expert[delay == d]) for d in rows}}
    print(f"{task}, noise scale {scale}, {args.samples} windows ({', '.join(str(int((delay == d).sum())) for d in rows)} "
          f"at d = {rows[0]}..{rows[-1]}), mean [standard error], normalized action units")
    for kind, title in (("fit", f"fit: squared error of the {tasks.execute} executed actions against the expert's"),
                        ("switch", "switch: squared jump to the first executed action (expert: its own step)"),
                        ("mismatch", "mismatch: squared error of what a request-aligned chunk assumes runs during the delay")):
        print(f"\n{title}\nmethod        " + "".join(f"{f'd={d}':>18}" for d in rows))
        for method, kinds in table.items():
            if kind in kinds:
                print(f"{method:<14}" + " " * 18 * (kind == "mismatch")
                      + "".join(f"{r['mean']:>9.4f} [{r['se']:.4f}]" for r in kinds[kind].values()))
    if args.out is not None:
        record = {"task": task, "noise_scale": scale, "samples": args.samples, "seed": args.seed,
                  "checkpoints": {m: str(p) for m, p in paths.items()}, "execute": tasks.execute, "table": table}
        with atomic_write(args.out) as tmp:
            tmp.write_text(json.dumps(record, indent=1))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
