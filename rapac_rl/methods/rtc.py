"""RTC: real-time chunking's inpainting guidance on the frozen base (:class:`~rapac_rl.baselines.RTCActor`).

``rtc`` weighs the pending prefix softly, ``rtc-hard`` masks it; both are request-aligned
and reuse the base's checkpoint.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from rapac_rl.methods.naive import LEARNED_TASKS
from rapac_rl.methods.registry import Method, MethodContext, load_checkpoint, register

if TYPE_CHECKING:
    from rapac_rl.baselines.rtc import RTCActor, RTCConfig
    from rapac_rl.policies.generator_actor import ChunkGenerator


def rtc_actor(data: dict, policy: ChunkGenerator, config: RTCConfig, **keys) -> RTCActor:
    """RTC's guidance with ``config`` on the base policy of base checkpoint ``data``."""
    from rapac_rl.baselines.rtc import RTCActor

    return RTCActor(policy, config, **keys)


def _guided(mask: str):
    def load(ctx: MethodContext, path: Path | None) -> RTCActor:
        from rapac_rl.baselines.rtc import RTCConfig

        return load_checkpoint(ctx, path, rtc=RTCConfig(execute=ctx.execute, mask=mask))

    return load


RTC = register(Method(
    name="rtc", label="RTC", description="RTC guidance on the frozen base (soft prefix weights), request-aligned",
    alignment="request", tasks=LEARNED_TASKS, load=_guided("soft"), reuses="base"))
RTC_HARD = register(Method(
    name="rtc-hard", label="RTC (hard mask)", description="RTC guidance with a hard prefix mask, request-aligned",
    alignment="request", tasks=LEARNED_TASKS, load=_guided("hard"), reuses="base", default=False))
