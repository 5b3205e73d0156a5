"""rapac_rl: delayed action-chunk execution for torchrl, RAPAC-DP and its baselines."""

__version__ = "0.1.0"
