"""Progress bars that stay readable in a log file: tqdm on a terminal, plain periodic lines elsewhere."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class LineProgress:
    """The part of tqdm's interface the commands use, printed as one plain line every ``interval`` seconds.

    A log file then gets lines like ``cells: 12/45 (27%), 1m40s`` instead of carriage returns
    and cursor escapes.

    Examples:
        >>> import io
        >>> log = io.StringIO()
        >>> bar = LineProgress(total=3, desc="cells", file=log, interval=0)
        >>> bar.update(2); bar.close()
        >>> log.getvalue().splitlines()[0].split(",")[0]
        'cells: 2/3 (67%)'
    """

    def __init__(self, total: int, desc: str, *, initial: int = 0, file: TextIO | None = None,
                 interval: float = 30.0, silent: bool = False):
        self.total, self.desc, self.n, self.silent = total, desc, initial, silent
        self.file, self.interval = file or sys.stderr, interval
        self.start = self.last = time.monotonic()
        self.printed = initial
        self.postfix = ""

    def update(self, n: int = 1) -> None:
        self.n += n
        if time.monotonic() - self.last >= self.interval:
            self._print()

    def set_postfix(self, **values) -> None:
        self.postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def close(self) -> None:
        if self.n != self.printed:
            self._print()

    def _print(self) -> None:
        if self.silent:
            return
        elapsed = int(time.monotonic() - self.start)
        share = f" ({self.n / self.total:.0%})" if self.total else ""
        extra = f", {self.postfix}" if self.postfix else ""
        print(f"{self.desc}: {self.n}/{self.total}{share}, {elapsed // 60}m{elapsed % 60:02d}s{extra}",
              file=self.file, flush=True)
        self.last, self.printed = time.monotonic(), self.n


def progress_bar(total: int, desc: str, *, initial: int = 0, disable: bool = False, leave: bool = True):
    """A tqdm bar when stderr is a terminal, else a :class:`LineProgress`; with ``disable``, one that prints nothing."""
    if disable or not sys.stderr.isatty():
        return LineProgress(total, desc, initial=initial, silent=disable)
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, initial=initial, leave=leave)
