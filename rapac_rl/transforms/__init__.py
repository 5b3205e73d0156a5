"""The robot-side executor, its delay models, and action noise."""

from rapac_rl.transforms.action_noise import ActionNoise
from rapac_rl.transforms.delay_models import DelayModel, FixedDelay, TraceDelay, UniformDelay
from rapac_rl.transforms.delayed_action_chunk import DelayedActionChunk

__all__ = ["ActionNoise", "DelayModel", "DelayedActionChunk", "FixedDelay", "TraceDelay", "UniformDelay"]
