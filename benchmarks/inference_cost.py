"""Inference cost per chunk: base, RAPAC (unmerged and merged LoRA), RTC and A2C2, as ratios to the base.

For each named model size it builds untrained models for a Kinetix-sized problem
(observation 108, action 6, horizon H = 8, d_max = 4, execute horizon K = 4, 5 Euler
steps) and times one chunk of each method on the same request batch:

  base               FlowActor: 5 Euler steps of the flow mixer
  base (2nd copy)    the same on a second copy: how far two identical timings differ
  rapac              RAPACActor as trained and evaluated: pending encoder + LoRA unmerged (each adapted
                     layer reuses its composed W + sBA until a factor changes; see LoRALinear)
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

Then the same for the diffusion transformer of each named size (--dit-sizes) on a
RoboMimic Can-sized problem (two observations of 23, action 7, H = 16, d_max = 7, K = 8;
"cpu": 4 x 128 with 10 DDIM steps, "paper": 8 x 256 with 100 DDPM steps): base, its
second copy, RAPAC unmerged and merged, and RTC (soft), at --dit-batches.

Run: python benchmarks/inference_cost.py [--sizes cpu,paper --batches 1,64 --repeats 20
                                          --dit-sizes cpu,paper --dit-batches 1,50 --dit-repeats 5]
"""

from __future__ import annotations

import argparse
import copy
import math
import time
from dataclasses import dataclass

import torch
from tensordict import TensorDict

from rapac_rl.baselines import A2C2Actor, A2C2Config, A2C2Head, RTCActor, RTCConfig
from rapac_rl.policies import (
    DiffusionActor, DiffusionPolicy, FlowActor, FlowMixerConfig, FlowPolicy, RAPACActor, RAPACConfig,
)
from rapac_rl.policies.lora import LoRALinear, lora_layers


@dataclass(frozen=True)
class Problem:
    """The shapes of a request: where the observation is read and its shape, A, H, d_max, K."""

    obs_key: str
    obs_shape: tuple[int, ...]
    action: int
    horizon: int
    max_delay: int
    execute: int


KINETIX = Problem("observation", (108,), 6, 8, 4, 4)
CAN = Problem("observation_history", (2, 23), 7, 16, 7, 8)
OBS, ACTION, HORIZON, MAX_DELAY, EXECUTE = KINETIX.obs_shape[0], KINETIX.action, KINETIX.horizon, KINETIX.max_delay, KINETIX.execute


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


def request(batch: int, generator: torch.Generator, problem: Problem = KINETIX) -> TensorDict:
    """A request batch with every entry any of the actors reads (delay 2, two pending actions)."""
    g, p = {"generator": generator}, problem
    mask = torch.arange(p.max_delay).expand(batch, p.max_delay) < 2
    return TensorDict({
        p.obs_key: torch.randn(batch, *p.obs_shape, **g), "noise": torch.randn(batch, p.horizon, p.action, **g),
        "pending": {"actions": torch.rand(batch, p.max_delay, p.action, **g) * mask.unsqueeze(-1), "mask": mask,
                    "delay": torch.full((batch, 1), 2)},
        "queue": {"actions": torch.rand(batch, p.horizon, p.action, **g),
                  "mask": torch.ones(batch, p.horizon, dtype=torch.bool)},
    }, batch_size=[batch])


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
    return methods, a2c2, fix, rapac.parameter_report(), lora_layers(rapac.policy.net)


def dit_build(size: str, generator: torch.Generator):
    """The diffusion-transformer policies of one size (as :func:`build`, without A2C2)."""
    torch.manual_seed(0)
    policy = DiffusionPolicy.named(size, obs_dim=CAN.obs_shape[-1], action_dim=CAN.action, horizon=CAN.horizon)
    randomize_zero_inits(policy, generator)
    policy.eval().requires_grad_(False)
    keys = {"noise_key": "noise"}
    rapac = RAPACActor(copy.deepcopy(policy), RAPACConfig(max_delay=CAN.max_delay), **keys)
    randomize_zero_inits(rapac, generator)
    rapac.eval().requires_grad_(False)
    methods = {
        "base": DiffusionActor(copy.deepcopy(policy), **keys).eval(),
        "base (2nd copy)": DiffusionActor(copy.deepcopy(policy), **keys).eval(),
        "rapac (unmerged)": rapac,
        "rapac merged": rapac.merged(),
        "rtc (soft)": RTCActor(copy.deepcopy(policy), RTCConfig(execute=CAN.execute, mask="soft"), **keys).eval(),
    }
    return methods, rapac.parameter_report(), lora_layers(rapac.policy.net)


def check(methods: dict, td: TensorDict) -> float:
    """The largest difference between the RAPAC variants' chunks (they compute one function).

    Each chunk starts from the same global RNG state (DDPM draws its step noise from it).
    """

    def chunk(actor):
        torch.manual_seed(0)
        return actor(td.clone())["action_chunk"]

    with torch.no_grad():
        ref = chunk(methods["rapac (unmerged)"])
        diffs = [(chunk(m) - ref).abs().max().item()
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


def time_batches(label: str, methods: dict, make_request, batches: list[int], repeats: int, args, summary: list,
                 extra=None) -> None:
    """Times every method (and ``extra(td, batch)``'s calls) at each batch size; prints and collects the rows."""
    for batch in batches:
        td = make_request(batch)
        worst = check(methods, td)
        calls = {k: (lambda m=m, td=td: m(td)) for k, m in methods.items()}
        if extra is not None:
            calls.update(extra(td, batch))
        best, n = time_all(calls, repeats, args.min_time, CLOCKS[args.clock])
        print(f"  batch {batch} ({n} chunks per timing; RAPAC variants agree to {worst:.1e})")
        print(f"    {'method':24s} {'ms/chunk':>9s} {'x base':>7s}")
        for k, v in best.items():
            print(f"    {k:24s} {v * 1e3:9.3f} {v / best['base']:7.2f}")
            summary.append((label, batch, k, v * 1e3, v / best["base"]))


def report_sizes(label: str, report: dict, layers: list[LoRALinear]) -> None:
    composed = sum(layer.in_features * layer.out_features for layer in layers)
    print(f"\nsize {label}: base {report['base']:,} parameters; LoRA r16 on {len(layers)} linears "
          f"{report['lora']:,} ({report['lora_share']:.2%} of base); encoder {report['encoder']:,}; "
          f"trainable {report['trainable']:,} ({report['trainable_share']:.2%}); unmerged rapac keeps "
          f"{composed:,} composed weights ({composed / report['base']:.0%} of base)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", default="cpu,paper", help="comma-separated named mixer sizes (cpu, paper)")
    parser.add_argument("--batches", default="1,64", help="comma-separated request batch sizes")
    parser.add_argument("--repeats", type=int, default=20, help="interleaved rounds; each method's best round counts")
    parser.add_argument("--dit-sizes", default="cpu,paper",
                        help="comma-separated named diffusion-transformer sizes (cpu, paper; empty: none)")
    parser.add_argument("--dit-batches", default="1,50", help="request batch sizes of the diffusion transformer")
    parser.add_argument("--dit-repeats", type=int, default=5, help="interleaved rounds for the diffusion transformer")
    parser.add_argument("--min-time", type=float, default=0.02,
                        help="seconds the base should take per timing; every method runs as many chunks")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--clock", default="thread", choices=sorted(CLOCKS),
                        help="thread: CPU time of this thread (not counting time the OS gave other "
                             "processes; right with --threads 1); wall: elapsed time")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    generator = torch.Generator().manual_seed(0)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), {args.clock} clock")
    summary = []
    if args.sizes:
        print(f"\nflow mixer, best of {args.repeats} interleaved rounds; obs {OBS}, action {ACTION}, H {HORIZON}, "
              f"d_max {MAX_DELAY}, K {EXECUTE}, 5 Euler steps")
    for size in filter(None, args.sizes.split(",")):
        methods, a2c2, fix, report, layers = build(size, generator)
        report_sizes(size, report, layers)

        def a2c2_calls(td, batch, a2c2=a2c2, fix=fix):
            step = control_step(batch, generator)

            def chunk_and_steps():
                a2c2(td)
                for _ in range(EXECUTE):
                    fix.inv(step)

            return {"a2c2 (chunk + K steps)": chunk_and_steps, "a2c2 step": lambda: fix.inv(step)}

        time_batches(size, methods, lambda b: request(b, generator), [int(b) for b in args.batches.split(",")],
                     args.repeats, args, summary, a2c2_calls)
    for size in filter(None, args.dit_sizes.split(",")):
        methods, report, layers = dit_build(size, generator)
        sampler = methods["base"].policy.schedule
        print(f"\ndiffusion transformer, best of {args.dit_repeats} interleaved rounds; obs 2 x {CAN.obs_shape[-1]}, action "
              f"{CAN.action}, H {CAN.horizon}, d_max {CAN.max_delay}, K {CAN.execute}, "
              f"{sampler.inference_steps} {sampler.sampler.upper()} steps")
        report_sizes(f"dit-{size}", report, layers)
        time_batches(f"dit-{size}", methods, lambda b: request(b, generator, CAN),
                     [int(b) for b in args.dit_batches.split(",")], args.dit_repeats, args, summary)
    print("\nratio to base (ms per chunk in brackets)")
    labels = list(dict.fromkeys(s for s, *_ in summary))
    cols = sorted({(s, b) for s, b, *_ in summary}, key=lambda sb: (labels.index(sb[0]), sb[1]))
    names = list(dict.fromkeys(k for _, _, k, *_ in summary))
    table = {(s, b, k): (ms, r) for s, b, k, ms, r in summary}
    print(f"{'method':24s}" + "".join(f" {f'{s}/{b}':>17s}" for s, b in cols))
    for k in names:
        cells = [table.get((s, b, k)) for s, b in cols]
        print(f"{k:24s}" + "".join(f" {f'{c[1]:.2f} ({c[0]:.2f})':>17s}" if c else f" {'-':>17s}" for c in cells))


if __name__ == "__main__":
    main()
