"""Policies: chunk actors, the flow base generator, RAPAC's compensation pathway, checkpoints."""

from rapac_rl.policies.checkpoint import CheckpointError, load_actor, load_policy, read_checkpoint, save_checkpoint
from rapac_rl.policies.chunk_actor import ChunkActor
from rapac_rl.policies.flow_mixer import MIXER_SIZES, FlowMixer, FlowMixerConfig
from rapac_rl.policies.flow_policy import FlowActor, FlowPolicy
from rapac_rl.policies.lora import LoRAConfig
from rapac_rl.policies.normalizer import Normalizer
from rapac_rl.policies.pending_encoder import PendingEncoder, PendingEncoderConfig
from rapac_rl.policies.rapac import VARIANTS, RAPACActor, RAPACConfig

__all__ = [
    "ChunkActor", "CheckpointError", "FlowActor", "FlowMixer", "FlowMixerConfig", "FlowPolicy", "LoRAConfig",
    "MIXER_SIZES", "Normalizer", "PendingEncoder", "PendingEncoderConfig", "RAPACActor", "RAPACConfig",
    "VARIANTS", "load_actor", "load_policy", "read_checkpoint", "save_checkpoint",
]
