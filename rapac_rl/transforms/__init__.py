"""The robot-side executor, its delay models, action noise, and observation histories."""

from rapac_rl.transforms.action_noise import ActionNoise
from rapac_rl.transforms.delay_estimators import ConstantDelay, DelayEstimator, LastDelay, OracleDelay, QuantileDelay
from rapac_rl.transforms.delay_models import DelayModel, FixedDelay, TraceDelay, UniformDelay
from rapac_rl.transforms.delayed_action_chunk import DelayedActionChunk
from rapac_rl.transforms.observation_history import ObservationHistory

__all__ = ["ActionNoise", "ConstantDelay", "DelayEstimator", "DelayModel", "DelayedActionChunk", "FixedDelay", "LastDelay",
           "ObservationHistory", "OracleDelay", "QuantileDelay", "TraceDelay", "UniformDelay"]
