"""Random generators for transforms, seeded by ``env.set_seed``.

torchrl's ``TransformedEnv.set_seed`` seeds only the base env. A :class:`SeededTransform`
extends ``set_seed`` on the env it is attached to, so that ``env.set_seed(s)`` (and thus
a collector's or a ``ParallelEnv`` worker's seeding) also seeds the transform's own
generator, with a stream derived from ``s`` and the transform's ``seed_salt``.
"""

from __future__ import annotations

import torch
from torchrl.envs import EnvBase, Transform

_MASK63 = (1 << 63) - 1


def derive_seed(seed: int, salt: int) -> int:
    """A 63-bit seed for stream ``salt`` of ``seed`` (splitmix64 finaliser)."""
    z = (int(seed) * 0x9E3779B97F4A7C15 + int(salt) * 0xBF58476D1CE4E5B9) & ((1 << 64) - 1)
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & ((1 << 64) - 1)
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & ((1 << 64) - 1)
    return (z ^ (z >> 31)) & _MASK63


class _SetSeedHook:
    """Replaces an env's ``set_seed``: seeds the env as before, then its seeded transforms.

    It holds plain references (no weakrefs, no bound methods) so that the env still pickles.
    """

    def __init__(self, env: EnvBase):
        self.env = env
        self.transforms: list[SeededTransform] = []

    def __call__(self, seed: int | None = None, static_seed: bool = False) -> int | None:
        out = type(self.env).set_seed(self.env, seed, static_seed=static_seed)
        if seed is not None:
            for transform in self.transforms:
                transform.seed(seed)
        return out


class SeededTransform(Transform):
    """A transform with its own ``torch.Generator``, seeded through ``env.set_seed``.

    Unseeded, the generator starts from torch's global generator, so
    ``torch.manual_seed`` makes runs reproducible too.
    """

    seed_salt: int = 0

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.generator = torch.Generator()
        self.generator.manual_seed(int(torch.randint(0, _MASK63, ())))

    def seed(self, seed: int) -> None:
        """Seeds this transform's generator (``env.set_seed`` calls it)."""
        self.generator.manual_seed(derive_seed(seed, self.seed_salt))

    def set_container(self, container) -> None:
        super().set_container(container)
        env = container
        while isinstance(env, Transform):
            env = env.__dict__.get("_container")
            env = env() if env is not None else None
        if isinstance(env, EnvBase):
            hook = env.__dict__.get("set_seed")
            if not isinstance(hook, _SetSeedHook):
                hook = _SetSeedHook(env)
                env.set_seed = hook
            if not any(t is self for t in hook.transforms):
                hook.transforms.append(self)
