"""The optional extras of ``pip install rapac-rl[...]`` and the error that names the missing one.

``pip install rapac-rl`` installs the core (torch, torchrl, tensordict, gymnasium, numpy,
tqdm): the executor, its delay models, chunk actors, collectors, the policies and the
baselines. The benchmarks and tools need more; :data:`EXTRAS` says which extra brings
which importable package, and :func:`extra_required` turns the ``ImportError`` of one of
them into a :class:`MissingExtra` that says what to install.

Example:
    >>> try:
    ...     with extra_required("kinetix"):
    ...         raise ModuleNotFoundError("No module named 'pymunk'", name="pymunk")  # as ``import pymunk`` would
    ... except MissingExtra as error:
    ...     print(error)
    pymunk is not installed; it comes with the optional extra [kinetix]: pip install 'rapac-rl[kinetix]'
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

#: extra -> the top-level packages it makes importable (pyproject's
#: ``[project.optional-dependencies]`` installs them; ``tests/test_install.py`` keeps both equal)
EXTRAS: dict[str, tuple[str, ...]] = {
    "kinetix": ("pymunk", "PIL"),
    "robomimic": ("robosuite", "mujoco", "h5py", "diffusers", "scipy"),
    "plot": ("matplotlib",),
    "remote": ("websockets", "msgpack"),
    "ray": ("ray",),
}


class MissingExtra(ImportError):
    """An optional package is not installed; the message names the extra that installs it."""

    def __init__(self, package: str, extra: str) -> None:
        super().__init__(f"{package} is not installed; it comes with the optional extra [{extra}]: "
                         f"pip install 'rapac-rl[{extra}]'", name=package)
        self.extra = extra


@contextmanager
def extra_required(extra: str) -> Iterator[None]:
    """Re-raises an ``ImportError`` of one of ``extra``'s packages inside the block as :class:`MissingExtra`.

    Other import errors pass through unchanged.
    """
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}; expected one of {sorted(EXTRAS)}")
    try:
        yield
    except MissingExtra:
        raise
    except ImportError as error:
        package = (error.name or "").partition(".")[0]
        if package not in EXTRAS[extra]:
            raise
        raise MissingExtra(package, extra) from error


__all__ = ["EXTRAS", "MissingExtra", "extra_required"]
