"""The robot-side executor, its delay models, action noise, observation histories and episode budgets."""

from rapac_rl.transforms.action_noise import ActionNoise
from rapac_rl.transforms.delay_estimators import ConstantDelay, DelayEstimator, LastDelay, OracleDelay, QuantileDelay
from rapac_rl.transforms.delay_models import DelayModel, FixedDelay, TraceDelay, UniformDelay
from rapac_rl.transforms.delayed_action_chunk import DelayedActionChunk
from rapac_rl.transforms.episode_budget import EpisodeBudget
from rapac_rl.transforms.observation_history import ObservationHistory

__all__ = ["ActionNoise", "ConstantDelay", "DelayEstimator", "DelayModel", "DelayedActionChunk", "EpisodeBudget",
           "FixedDelay", "LastDelay", "ObservationHistory", "OracleDelay", "QuantileDelay", "TraceDelay", "UniformDelay"]
