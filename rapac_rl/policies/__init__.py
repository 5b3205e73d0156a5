"""Policies: chunk actors, the flow and diffusion base generators, RAPAC's compensation pathway, checkpoints.

A checkpoint loads into the actor of its method with :func:`rapac_rl.methods.load_actor`.
"""

from rapac_rl.policies.checkpoint import CheckpointError, load_policy, read_checkpoint, save_checkpoint
from rapac_rl.policies.chunk_actor import ChunkActor
from rapac_rl.policies.diffusion_policy import DiffusionActor, DiffusionPolicy, NoiseSchedule
from rapac_rl.policies.dit import DIT_SIZES, DiffusionTransformer, DiTConfig
from rapac_rl.policies.ema import EMA
from rapac_rl.policies.flow_mixer import MIXER_SIZES, FlowMixer, FlowMixerConfig
from rapac_rl.policies.flow_policy import FlowActor, FlowPolicy
from rapac_rl.policies.generator_actor import HISTORY_KEY, GeneratorActor
from rapac_rl.policies.lora import LoRAConfig
from rapac_rl.policies.normalizer import Normalizer
from rapac_rl.policies.pending_encoder import PendingEncoder, PendingEncoderConfig
from rapac_rl.policies.pending_tokens import PendingTokenConfig, PendingTokenEncoder
from rapac_rl.policies.rapac import VARIANTS, RAPACActor, RAPACConfig

__all__ = [
    "CheckpointError", "ChunkActor", "DIT_SIZES", "DiTConfig", "DiffusionActor", "DiffusionPolicy",
    "DiffusionTransformer", "EMA", "FlowActor", "FlowMixer", "FlowMixerConfig", "FlowPolicy", "GeneratorActor",
    "HISTORY_KEY", "LoRAConfig", "MIXER_SIZES", "NoiseSchedule", "Normalizer", "PendingEncoder",
    "PendingEncoderConfig", "PendingTokenConfig", "PendingTokenEncoder", "RAPACActor", "RAPACConfig", "VARIANTS",
    "load_policy", "read_checkpoint", "save_checkpoint",
]
