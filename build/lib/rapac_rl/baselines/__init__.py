"""Baselines on the frozen flow policy: RTC guidance and the A2C2 correction head."""

from rapac_rl.baselines.a2c2 import A2C2Actor, A2C2Config, A2C2Correction, A2C2Head, a2c2_samples
from rapac_rl.baselines.rtc import RTCActor, RTCConfig, prefix_weights

__all__ = ["A2C2Actor", "A2C2Config", "A2C2Correction", "A2C2Head", "RTCActor", "RTCConfig",
           "a2c2_samples", "prefix_weights"]
