"""RAPAC's trainable parameters on each base, next to the paper's figures (no training, no timing).

For each task shape and named size it builds the base and the full RAPAC pathway
(LoRA r16 on every projection the base lists, plus the pending encoder) and prints the
frozen base, LoRA and encoder counts and LoRA's share of the base.

Run: python benchmarks/parameter_counts.py
"""

from __future__ import annotations

from rapac_rl.policies import DiffusionPolicy, FlowMixerConfig, FlowPolicy, RAPACActor, RAPACConfig
from rapac_rl.policies.lora import lora_layers

#: (label, base factory, d_max, the paper's LoRA figure)
CASES = [
    ("kinetix flow {size} (obs 108, act 6, H 8)",
     lambda size: FlowPolicy(FlowMixerConfig.named(size, obs_dim=108, action_dim=6)), 4, "277K, 9.02%"),
    ("robomimic can/square dit {size} (obs 2 x 23, act 7, H 16)",
     lambda size: DiffusionPolicy.named(size, obs_dim=23, action_dim=7), 7, "805K, 2.57%"),
    ("robomimic transport dit {size} (obs 2 x 59, act 14, H 16)",
     lambda size: DiffusionPolicy.named(size, obs_dim=59, action_dim=14), 7, "-"),
]


def main() -> None:
    print(f"{'base':58s} {'frozen base':>12s} {'LoRA':>9s} {'share':>7s} {'encoder':>9s} {'layers':>6s}  paper (LoRA)")
    for label, make, max_delay, paper in CASES:
        for size in ("cpu", "paper"):
            actor = RAPACActor(make(size), RAPACConfig(max_delay=max_delay))
            r = actor.parameter_report()
            print(f"{label.format(size=size):58s} {r['base']:12,} {r['lora']:9,} {r['lora_share']:7.2%} "
                  f"{r['encoder']:9,} {len(lora_layers(actor.policy.net)):6d}  {paper if size == 'paper' else ''}")


if __name__ == "__main__":
    main()
