"""Command-line pieces the entry points share: one-line errors and integer argument types.

Every command ends bad input with one line on stderr and a non-zero exit status: a usage
error (a bad or conflicting flag) as ``<prog>: error: <message> (see <prog> --help)`` with
status 2 (:class:`ArgumentParser`), anything found later (a missing file, a checkpoint that
does not fit) as ``error: <message>`` with status 1 (:func:`fail`, :func:`one_line_errors`).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import sys
from collections.abc import Callable, Iterator
from typing import NoReturn


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are one line, naming the bad value and ``--help``.

    Run as a console script of pyproject.toml (``rapac-eval``), its ``prog`` is that name.
    """

    def __init__(self, *args, **kwargs):
        script = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ""
        if script.startswith("rapac-") and kwargs.get("prog"):
            kwargs["prog"] = script
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def fail(message: str) -> SystemExit:
    """The one-line error a command ends with once its flags are parsed (exit status 1, no traceback).

    Examples:
        >>> fail("--out x: cannot write there").code
        'error: --out x: cannot write there'
    """
    return SystemExit(f"error: {message}")


@contextlib.contextmanager
def one_line_errors() -> Iterator[None]:
    """Within the block, a missing file or a checkpoint that does not fit ends the command with :func:`fail`."""
    try:
        yield
    except FileNotFoundError as error:
        raise fail(str(error)) from None
    except ValueError as error:
        checkpoint = sys.modules.get("rapac_rl.policies.checkpoint")
        if checkpoint is not None and isinstance(error, checkpoint.CheckpointError):
            raise fail(str(error)) from None
        raise


def non_negative_int(text: str) -> int:
    """An argparse type: ``"3"`` -> 3; negative numbers and non-integers are refused."""
    if not re.fullmatch(r"\d+", text.strip()):
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return int(text)


def positive_int(text: str) -> int:
    """An argparse type: ``"3"`` -> 3; 0, negative numbers and non-integers are refused."""
    value = non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def non_negative_float(text: str) -> float:
    """An argparse type: ``"0.5"`` -> 0.5; negative, infinite and non-numbers are refused."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0 <= value < math.inf:
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def int_list(text: str) -> list[int]:
    """An argparse type for non-negative integers: ``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,2,5"`` -> [0, 2, 5].

    Examples:
        >>> int_list("0-2,5")
        [0, 1, 2, 5]
    """
    values: list[int] = []
    for part in text.split(","):
        match = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not match:
            raise argparse.ArgumentTypeError(
                f"expected non-negative integers like '0-4' or '0,2,4', got {text!r}")
        lo, hi = int(match[1]), int(match[2] if match[2] is not None else match[1])
        if hi < lo:
            raise argparse.ArgumentTypeError(f"the range {part.strip()!r} is empty; write low-high with low <= high")
        values += range(lo, hi + 1)
    return list(dict.fromkeys(values))


def float_vector(size: int) -> Callable[[str], tuple[float, ...]]:
    """An argparse type factory: ``float_vector(3)("1,0,-0.5")`` -> (1.0, 0.0, -0.5); any other count
    of entries, or an entry that is not a finite number, is refused.

    Examples:
        >>> float_vector(2)("0.5, 1")
        (0.5, 1.0)
    """
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            values = ()
        if len(values) != size or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"expected {size} comma-separated numbers, got {text!r}")
        return values

    return parse
