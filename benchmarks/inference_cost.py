"""Inference cost per chunk: base, RAPAC (unmerged and merged LoRA), RTC and A2C2, as ratios to the base.

For each named model size it builds untrained models for a Kinetix-sized problem
(observation 108, action 6, horizon H = 8, d_max = 4, execute horizon K = 4, 5 Euler
steps) and times one chunk of each method on the same request batch:

  base               FlowActor: 5 Euler steps of the flow mixer
  base (2nd copy)    the same on a second copy: how far two identical timings differ
  rapac              RAPACActor as trained and evaluated: pending encoder + LoRA unmerged
  rapac merged       RAPACActor.merged(): LoRA folded into the base weights, encoder still runs
  rapac B(Ax) only   rapac with LoRALinear.compose_factors = False (always the factored order)
  rapac via peft     rapac with peft's LoRA layers and the same weights (the earlier implementation)
  rtc (soft)         RTCActor: each Euler step adds a vector-Jacobian product
  a2c2               the base chunk plus K per-step A2C2Correction calls (its head, per executed action)
  a2c2 step          one A2C2Correction call (what the robot side adds per control step)

Every timing is the best of --repeats rounds, by default in CPU time of the calling
thread (with one torch thread all the work runs on it, and time the OS gives other
processes on a shared machine is not counted); within a round the methods run one after
the other, each for the same number of chunks, starting from a different method each
round. Layers that start at zero (adaLN-zero modulations, output layers, LoRA B, the
encoder's output) get small random weights so that no path is the zero function; that
does not change what is computed, only the values. Before timing, the RAPAC variants
are checked against each other (same chunk up to float rounding).

Run: python benchmarks/inference_cost.py [--sizes cpu,paper --batches 1,64 --repeats 20]
"""

from __future__ import annotations

import argparse
import copy
import math
import time

import torch
from tensordict import TensorDict

from rapac_rl.baselines import A2C2Actor, A2C2Config, A2C2Head, RTCActor, RTCConfig
from rapac_rl.policies import FlowActor, FlowMixerConfig, FlowPolicy, RAPACActor, RAPACConfig
from rapac_rl.policies.lora import LoRALinear, lora_layers

OBS, ACTION, HORIZON, MAX_DELAY, EXECUTE = 108, 6, 8, 4, 4


def randomize_zero_inits(module: torch.nn.Module, generator: torch.Generator) -> None:
    """Gives every all-zero weight small random values (timing is value-independent; this keeps every path live)."""
    with torch.no_grad():
        for p in module.parameters():
            if p.numel() and not p.any():
                p.copy_(torch.randn(p.shape, generator=generator) * 0.02)


class Factored(torch.nn.Module):
    """Runs an actor with ``LoRALinear.compose_factors = False`` (always ``B (A x)``)."""

    def __init__(self, actor):
        super().__init__()
        self.actor = actor

    def forward(self, td):
        LoRALinear.compose_factors = False
        try:
            return self.actor(td)
        finally:
            LoRALinear.compose_factors = True


def peft_copy(actor: RAPACActor, base: FlowPolicy) -> RAPACActor:
    """``actor`` with its LoRA layers replaced by peft's, holding the same weights (same state-dict names)."""
    from peft import LoraConfig, inject_adapter_in_model

    lora = actor.config.lora
    net = copy.deepcopy(base.net)
    inject_adapter_in_model(LoraConfig(r=lora.rank, lora_alpha=lora.alpha, lora_dropout=lora.dropout,
                                       target_modules=list(lora.targets), bias="none"), net)
    net.load_state_dict(actor.policy.net.state_dict())
    out = copy.deepcopy(actor)
    out.policy.net = net.eval().requires_grad_(False)
    return out


def request(batch: int, generator: torch.Generator) -> TensorDict:
    """A request batch with every entry any of the actors reads (delay 2, two pending actions)."""
    g = {"generator": generator}
    mask = torch.arange(MAX_DELAY).expand(batch, MAX_DELAY) < 2
    return TensorDict(
        observation=torch.randn(batch, OBS, **g), noise=torch.randn(batch, HORIZON, ACTION, **g),
        pending={"actions": torch.rand(batch, MAX_DELAY, ACTION, **g) * mask.unsqueeze(-1), "mask": mask,
                 "delay": torch.full((batch, 1), 2)},
        queue={"actions": torch.rand(batch, HORIZON, ACTION, **g), "mask": torch.ones(batch, HORIZON, dtype=torch.bool)},
        batch_size=[batch])


def control_step(batch: int, generator: torch.Generator) -> TensorDict:
    """What A2C2Correction reads at one control step: observation, the executor's action and its index."""
    return TensorDict(observation=torch.randn(batch, OBS, generator=generator),
                      action=torch.rand(batch, ACTION, generator=generator),
                      executed_index=torch.full((batch, 1), 2), batch_size=[batch])


def build(size: str, generator: torch.Generator):
    """The policies of one size: (label -> callable(request td)), the parameter report, the checks."""
    torch.manual_seed(0)
    policy = FlowPolicy(FlowMixerConfig.named(size, obs_dim=OBS, action_dim=ACTION, horizon=HORIZON))
    randomize_zero_inits(policy, generator)
    policy.eval().requires_grad_(False)
    keys = {"noise_key": "noise"}
    base = FlowActor(copy.deepcopy(policy), **keys).eval()
    rapac = RAPACActor(copy.deepcopy(policy), RAPACConfig(max_delay=MAX_DELAY), **keys)
    randomize_zero_inits(rapac, generator)
    rapac.eval().requires_grad_(False)
    head = A2C2Head(A2C2Config(obs_dim=OBS, action_dim=ACTION, horizon=HORIZON))
    randomize_zero_inits(head, generator)
    a2c2 = A2C2Actor(copy.deepcopy(policy), head.eval().requires_grad_(False), **keys).eval()
    fix = a2c2.correction()
    methods = {
        "base": base,
        "base (2nd copy)": FlowActor(copy.deepcopy(policy), **keys).eval(),
        "rapac (unmerged)": rapac,
        "rapac merged": rapac.merged(),
        "rapac B(Ax) only": Factored(rapac),
    }
    try:
        methods["rapac via peft"] = peft_copy(rapac, policy)
    except ImportError:
        pass
    methods["rtc (soft)"] = RTCActor(copy.deepcopy(policy), RTCConfig(execute=EXECUTE, mask="soft"), **keys).eval()
    return methods, a2c2, fix, rapac.parameter_report(), len(lora_layers(rapac.policy.net))


def check(methods: dict, td: TensorDict) -> float:
    """The largest difference between the RAPAC variants' chunks (they compute one function)."""
    with torch.no_grad():
        ref = methods["rapac (unmerged)"](td.clone())["action_chunk"]
        diffs = [(m(td.clone())["action_chunk"] - ref).abs().max().item()
                 for name, m in methods.items() if name.startswith("rapac ") and name != "rapac (unmerged)"]
    worst = max(diffs)
    if worst > 1e-4:
        raise AssertionError(f"the RAPAC variants disagree by {worst:g}")
    return worst


CLOCKS = {"thread": time.thread_time, "wall": time.perf_counter}


def time_all(calls: dict, repeats: int, min_time: float, clock=time.thread_time) -> tuple[dict[str, float], int]:
    """Best-of-``repeats`` seconds per call of each callable, interleaved, with a rotating start."""
    with torch.no_grad():
        for f in calls.values():
            f()
        t0 = clock()
        calls["base"]()
        n = max(1, math.ceil(min_time / max(clock() - t0, 1e-9)))
        best = {k: math.inf for k in calls}
        names = list(calls)
        for r in range(repeats):
            for k in names[r % len(names):] + names[:r % len(names)]:
                f = calls[k]
                t0 = clock()
                for _ in range(n):
                    f()
                best[k] = min(best[k], (clock() - t0) / n)
    return best, n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", default="cpu,paper", help="comma-separated named mixer sizes (cpu, paper)")
    parser.add_argument("--batches", default="1,64", help="comma-separated request batch sizes")
    parser.add_argument("--repeats", type=int, default=20, help="interleaved rounds; each method's best round counts")
    parser.add_argument("--min-time", type=float, default=0.02,
                        help="seconds the base should take per timing; every method runs as many chunks")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--clock", default="thread", choices=sorted(CLOCKS),
                        help="thread: CPU time of this thread (not counting time the OS gave other "
                             "processes; right with --threads 1); wall: elapsed time")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    generator = torch.Generator().manual_seed(0)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), {args.clock} clock, best of {args.repeats} interleaved "
          f"rounds; obs {OBS}, action {ACTION}, H {HORIZON}, d_max {MAX_DELAY}, K {EXECUTE}, 5 Euler steps")
    summary = []
    for size in args.sizes.split(","):
        methods, a2c2, fix, report, n_layers = build(size, generator)
        print(f"\nsize {size}: base {report['base']:,} parameters; LoRA r16 on {n_layers} linears "
              f"{report['lora']:,} ({report['lora_share']:.2%} of base); encoder {report['encoder']:,}; "
              f"trainable {report['trainable']:,} ({report['trainable_share']:.2%})")
        for batch in (int(b) for b in args.batches.split(",")):
            td, step = request(batch, generator), control_step(batch, generator)
            worst = check(methods, td)

            def a2c2_chunk(td=td, step=step):
                a2c2(td)
                for _ in range(EXECUTE):
                    fix.inv(step)

            calls = {k: (lambda m=m, td=td: m(td)) for k, m in methods.items()}
            calls["a2c2 (chunk + K steps)"] = a2c2_chunk
            calls["a2c2 step"] = lambda step=step: fix.inv(step)
            best, n = time_all(calls, args.repeats, args.min_time, CLOCKS[args.clock])
            print(f"  batch {batch} ({n} chunks per timing; RAPAC variants agree to {worst:.1e})")
            print(f"    {'method':24s} {'ms/chunk':>9s} {'x base':>7s}")
            for k, v in best.items():
                print(f"    {k:24s} {v * 1e3:9.3f} {v / best['base']:7.2f}")
                summary.append((size, batch, k, v * 1e3, v / best["base"]))
    print("\nratio to base (ms per chunk in brackets)")
    cols = sorted({(s, b) for s, b, *_ in summary}, key=lambda sb: (args.sizes.split(",").index(sb[0]), sb[1]))
    names = list(dict.fromkeys(k for _, _, k, *_ in summary))
    table = {(s, b, k): (ms, r) for s, b, k, ms, r in summary}
    print(f"{'method':24s}" + "".join(f" {f'{s}/{b}':>17s}" for s, b in cols))
    for k in names:
        cells = [table.get((s, b, k)) for s, b in cols]
        print(f"{k:24s}" + "".join(f" {f'{c[1]:.2f} ({c[0]:.2f})':>17s}" if c else f" {'-':>17s}" for c in cells))


if __name__ == "__main__":
    main()
