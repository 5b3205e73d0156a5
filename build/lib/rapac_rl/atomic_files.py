"""Atomic file writes: a temporary file in the target's folder, then ``os.replace``."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_write(path: str | Path) -> Iterator[Path]:
    """Yields a temporary path to write ``path``'s new content to.

    On a clean exit the temporary file is flushed to disk and replaces ``path``; on an error it
    is removed. A crash therefore leaves either the old file or the new one, never a partial
    one. The temporary name ends with ``path``'s suffix, so writers that pick a format from the
    name (``savefig``, ``np.savez``) see the right one.

    Example:
        >>> import tempfile, pathlib
        >>> target = pathlib.Path(tempfile.mkdtemp()) / "out.txt"
        >>> with atomic_write(target) as tmp:
        ...     _ = tmp.write_text("done")
        >>> target.read_text()
        'done'
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates it owner-only
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json_atomic(path: str | Path, data) -> None:
    """Writes ``data`` as JSON (indent 1) so that a crash leaves either the old or the new file.

    Example:
        >>> import tempfile, pathlib
        >>> target = pathlib.Path(tempfile.mkdtemp()) / "out.json"
        >>> write_json_atomic(target, {"a": [1, 2]})
        >>> json.loads(target.read_text())
        {'a': [1, 2]}
    """
    with atomic_write(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1))
