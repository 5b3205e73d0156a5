"""The original Kinetix (JAX, jax2d) as a reference, stepped in a subprocess of its own venv.

The project never imports jax: :class:`ReferenceKinetix` starts
:mod:`~.reference_worker` with the reference venv's python (made by
``scripts/kinetix_reference_setup.sh``) and exchanges numpy arrays with it over a pipe.
It loads the reference level files themselves (``../shared/kinetix/levels`` beside the
repository, or ``$KINETIX_LEVELS``), so what it runs is Kinetix's own reading of the level.

Example:
    >>> import numpy as np
    >>> if reference_available():
    ...     with ReferenceKinetix("h17_unicycle", num_envs=2) as ref:
    ...         out = ref.step(np.zeros((2, 6)))
    ...     assert out["position"].shape == (2, 8, 2)
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np

from . import reference_worker

REPO_ROOT = Path(__file__).resolve().parents[3]
#: the reference venv's python; ``$KINETIX_REFERENCE_PYTHON`` overrides it
REFERENCE_PYTHON = REPO_ROOT / ".venv-kinetix-ref" / "bin" / "python"
#: Kinetix's own level files; ``$KINETIX_LEVELS`` overrides it
REFERENCE_LEVELS = REPO_ROOT.parent / "shared" / "kinetix" / "levels"
SETUP_HINT = "run scripts/kinetix_reference_setup.sh (or set $KINETIX_REFERENCE_PYTHON)"


def reference_python() -> Path:
    """The python that runs the reference (it has kinetix-env and jax)."""
    return Path(os.environ.get("KINETIX_REFERENCE_PYTHON", REFERENCE_PYTHON))


def reference_levels() -> Path:
    """The folder of Kinetix's own level files."""
    return Path(os.environ.get("KINETIX_LEVELS", REFERENCE_LEVELS))


def reference_available() -> bool:
    """Whether the reference venv and the level files are both there."""
    return reference_python().exists() and reference_levels().is_dir()


class ReferenceError(RuntimeError):
    """The reference is missing or its worker failed."""


class ReferenceKinetix:
    """``num_envs`` copies of one level in the original Kinetix, no action noise.

    Each call returns the state of every active shape of the level file, in Kinetix's
    global shape order (polygons, then circles), which is the project's scene order
    (``Scene.kinetix_indices``): ``position`` [N, S, 2] (centroids), ``rotation`` [N, S]
    (not wrapped), ``velocity`` [N, S, 2] and ``angular_velocity`` [N, S], float64.

    Args:
        level: a level name (its file is looked up in :func:`reference_levels`) or a path.
        num_envs: copies stepped together.
        python: the reference venv's python (default :func:`reference_python`).
    """

    def __init__(self, level: str, num_envs: int = 1, python: str | Path | None = None) -> None:
        python = Path(python) if python is not None else reference_python()
        if not python.exists():
            raise ReferenceError(f"no reference python at {python}: {SETUP_HINT}")
        self.num_envs = num_envs
        # compiling the step takes about a minute; jax keeps it on disk for the next run
        env = dict(os.environ, JAX_PLATFORMS="cpu")
        env.setdefault("JAX_COMPILATION_CACHE_DIR", str(python.parents[1] / "jax-cache"))
        self._process = subprocess.Popen([str(python), reference_worker.__file__], env=env,
                                         stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        self.load(level)

    def load(self, level: str) -> dict[str, np.ndarray]:
        """Switches every copy to ``level`` (a name or a level file) at its start state; returns it.

        The worker keeps its compiled step, so one worker serves all 12 levels cheaply.
        """
        path = Path(level) if level.endswith(".json") else reference_levels() / f"{level}.json"
        if not path.exists():
            raise ReferenceError(f"no Kinetix level file {path} (set $KINETIX_LEVELS)")
        start = self._call("load", level=np.array(str(path)), num_envs=np.array(self.num_envs))
        self.shape_index = start.pop("shape_index")
        self.start = start
        return start

    def _call(self, cmd: str, **arrays: np.ndarray) -> dict[str, np.ndarray]:
        if self._process.poll() is not None:
            raise ReferenceError(f"the reference worker has exited (code {self._process.returncode})")
        reference_worker.write_message(self._process.stdin, {"cmd": np.array(cmd), **arrays})
        answer = reference_worker.read_message(self._process.stdout)
        if answer is None:
            raise ReferenceError(f"the reference worker died during {cmd!r} (code {self._process.wait()})")
        if "error" in answer:
            raise ReferenceError(f"the reference failed on {cmd!r}: {answer['error']}")
        return answer

    def reset(self, env_ids: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Restarts the chosen copies (all by default); returns every copy's state."""
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        return self._call("reset", ids=ids)

    def step(self, action: np.ndarray) -> dict[str, np.ndarray]:
        """One control step (2 physics steps) of every copy under ``action`` [N, 6], used as given.

        Returns the state plus ``reward`` [N] (sparse: -1 red, +1 blue, 0) and ``done`` [N]
        as Kinetix decides them.
        """
        action = np.asarray(action, dtype=np.float32).reshape(self.num_envs, 6)
        return self._call("step", action=action)

    def close(self) -> None:
        """Stops the worker."""
        if self._process.poll() is None:
            self._call("close")
            self._process.stdin.close()
            self._process.stdout.close()
            self._process.wait()

    def __enter__(self) -> ReferenceKinetix:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["ReferenceKinetix", "ReferenceError", "reference_available", "reference_python",
           "reference_levels", "REFERENCE_PYTHON", "REFERENCE_LEVELS"]
