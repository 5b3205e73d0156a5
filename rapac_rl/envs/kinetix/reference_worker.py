"""The reference side of :mod:`~.reference`: the original Kinetix (JAX, jax2d) behind a pipe.

Run by the reference venv's python as a script (``scripts/kinetix_reference_setup.sh``
makes the venv), never imported by the project: it needs only numpy, jax and kinetix-env.
It reads requests from stdin and answers on stdout, each message an 8-byte little-endian
length followed by an ``.npz`` archive (see :func:`read_message`). Requests carry ``cmd``:

- ``load``: ``level`` (path of a Kinetix level file), ``num_envs``: N copies at its start
  state; answers ``shape_index`` (the global shape index of each active shape: polygons,
  then circles) and the state below.
- ``reset``: ``ids``: restarts those copies; answers the state.
- ``step``: ``action`` [N, 6] (used as given: the caller clips it): one control step of
  every copy, no action noise; answers the state, ``reward`` [N] (sparse: -1, 0 or +1)
  and ``done`` [N] (Kinetix's own rule: a non-zero reward, a NaN or the step limit).
- ``close``: ends the worker.

The state of every active shape: ``position`` [N, S, 2] (centroid), ``rotation`` [N, S],
``velocity`` [N, S, 2], ``angular_velocity`` [N, S], all float64.
"""

from __future__ import annotations

import io
import os
import struct
import sys

import numpy as np


def read_message(stream) -> dict[str, np.ndarray] | None:
    """One length-prefixed ``.npz`` message from a binary stream; None at its end."""
    header = stream.read(8)
    if len(header) < 8:
        return None
    (size,) = struct.unpack("<Q", header)
    with np.load(io.BytesIO(stream.read(size)), allow_pickle=False) as archive:
        return {key: archive[key] for key in archive.files}


def write_message(stream, message: dict[str, np.ndarray]) -> None:
    """Writes ``message`` as a length-prefixed ``.npz`` archive and flushes."""
    buffer = io.BytesIO()
    np.savez(buffer, **message)
    data = buffer.getvalue()
    stream.write(struct.pack("<Q", len(data)) + data)
    stream.flush()


class _Reference:
    """N copies of one level in Kinetix, stepped by one jitted, vmapped call.

    The compiled step is kept per (static parameters, N) across levels: the 12 levels share
    their static parameters, so one compilation (about a minute) serves them all.
    """

    _compiled: dict = {}

    def __init__(self, level: str, num_envs: int) -> None:
        import jax
        import jax.numpy as jnp
        from kinetix.util.saving import load_from_json_file

        start, static_params, params = load_from_json_file(os.path.abspath(level))
        # through numpy: no weakly typed leaves, so that every level and step hits one compilation
        strong = lambda x: jnp.asarray(np.asarray(x))  # noqa: E731
        self.params = jax.tree.map(strong, params.replace(dense_reward_scale=0.0))
        start = jax.tree.map(strong, start)
        self.jnp = jnp
        self.num_envs = num_envs
        self.shape_index = np.flatnonzero(np.concatenate(
            [np.asarray(start.polygon.active), np.asarray(start.circle.active)]))
        self.states = jax.tree.map(lambda x: jnp.stack([x] * num_envs), start)
        self.start = start
        key = (static_params, num_envs)
        if key not in self._compiled:
            self._compiled[key] = self._compile(static_params)
        self._step, self._reset = self._compiled[key]

    @staticmethod
    def _compile(static_params):
        import jax
        import jax.numpy as jnp
        from kinetix.environment.env import make_kinetix_env
        from kinetix.environment.spaces import ActionType, ObservationType

        env = make_kinetix_env(ActionType.CONTINUOUS, ObservationType.SYMBOLIC_FLAT, None,
                               None, static_params, auto_reset=False)
        key = jax.random.PRNGKey(0)  # the continuous step draws nothing from it

        def step(state, action, params):
            _, state, reward, done, _ = env.step(key, state, action, params)
            return state, reward, done

        def reset(states, mask, start):
            return jax.tree.map(
                lambda s, x: jnp.where(mask.reshape((-1,) + (1,) * (s.ndim - 1)), x[None], s), states, start)

        return jax.jit(jax.vmap(step, in_axes=(0, 0, None))), jax.jit(reset)

    def reset(self, ids: np.ndarray) -> dict[str, np.ndarray]:
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[ids] = True
        self.states = self._reset(self.states, self.jnp.asarray(mask), self.start)
        return self.state()

    def step(self, action: np.ndarray) -> dict[str, np.ndarray]:
        action = self.jnp.asarray(action, dtype=self.jnp.float32)
        self.states, reward, done = self._step(self.states, action, self.params)
        out = self.state()
        out["reward"] = np.asarray(reward, dtype=np.float64)
        out["done"] = np.asarray(done, dtype=bool)
        return out

    def state(self) -> dict[str, np.ndarray]:
        polygon, circle = self.states.polygon, self.states.circle

        def both(field: str) -> np.ndarray:
            joined = np.concatenate([np.asarray(getattr(polygon, field)), np.asarray(getattr(circle, field))], axis=1)
            return joined[:, self.shape_index].astype(np.float64)

        return {"position": both("position"), "rotation": both("rotation"),
                "velocity": both("velocity"), "angular_velocity": both("angular_velocity")}


def serve(requests, answers) -> None:
    """Answers requests until ``close`` or the end of ``requests``; errors go back as ``error``."""
    reference = None
    while (request := read_message(requests)) is not None:
        cmd = str(request["cmd"])
        try:
            if cmd == "close":
                write_message(answers, {})
                return
            if cmd == "load":
                reference = _Reference(str(request["level"]), int(request["num_envs"]))
                answer = reference.state()
                answer["shape_index"] = reference.shape_index
            elif reference is None:
                raise RuntimeError(f"{cmd!r} before 'load'")
            elif cmd == "reset":
                answer = reference.reset(request["ids"])
            elif cmd == "step":
                answer = reference.step(request["action"])
            else:
                raise ValueError(f"unknown command {cmd!r}")
        except Exception as error:  # the caller raises it with the worker's message
            answer = {"error": np.array(f"{type(error).__name__}: {error}")}
        write_message(answers, answer)


if __name__ == "__main__":
    answers = sys.stdout.buffer
    sys.stdout = sys.stderr  # anything the libraries print must not corrupt the pipe
    serve(sys.stdin.buffer, answers)
