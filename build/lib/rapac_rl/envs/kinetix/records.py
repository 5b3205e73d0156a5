"""Fast batched reads and writes of every body's record in many pymunk spaces.

``pymunk.batch`` copies body data into a buffer with one C call per space. Its public
functions allocate a small C struct on every call, which costs more than the copy for
scenes this small; :class:`BodyRecords` prepares those structs once per space and calls
the same C iterators directly, with numpy views on pymunk's own buffers (re-made if
pymunk ever moves them). Records follow ``pymunk.batch``'s layout for
ANGLE | POSITION | VELOCITY | ANGULAR_VELOCITY: ``(angle, x, y, vx, vy, w)``, in the
space's body order, its static body included.

Example:
    >>> import pymunk
    >>> space = pymunk.Space()
    >>> body = pymunk.Body(1.0, 1.0); body.position = (1.0, 2.0)
    >>> space.add(body, pymunk.Circle(body, 0.1))
    >>> io = BodyRecords([space])
    >>> io.read()[0, io.row_of(space, body)].tolist()
    [0.0, 1.0, 2.0, 0.0, 0.0, 0.0]
"""

from __future__ import annotations

import numpy as np
import pymunk
import pymunk.batch as pb

ALL = (pb.BodyFields.ANGLE | pb.BodyFields.POSITION | pb.BodyFields.VELOCITY
       | pb.BodyFields.ANGULAR_VELOCITY)
_GET = pb.ffi.addressof(pb.lib, "pmSpaceBodyGetIteratorFuncBatched")


def _job(buffer: pb.Buffer, fields: pb.BodyFields):
    job = pb.ffi.new("pmBatchedData *")
    job.fields = fields.value
    job.floatArray = buffer._float_arr
    job.intArray = buffer._int_arr
    return job


class BodyRecords:
    """Reads all records [N, R, 6] of N spaces in one C call each, and writes them back.

    All spaces must hold the same number of bodies (copies of one scene).
    """

    def __init__(self, spaces: list[pymunk.Space]) -> None:
        self._space_objects = list(spaces)
        self._spaces = [s._space for s in spaces]
        self._read_buffers = [pb.Buffer() for _ in spaces]
        self._read_jobs = [_job(b, ALL) for b in self._read_buffers]
        self.num_records = len(self._ids(spaces[0]))  # the space's static body included
        self.records = np.zeros((len(spaces), self.num_records, 6))
        self._views: list = [None] * len(spaces)
        self._pointers: list = [None] * len(spaces)
        self.read()

    @staticmethod
    def _ids(space: pymunk.Space) -> list[int]:
        buffer = pb.Buffer()
        pb.get_space_bodies(space, pb.BodyFields.BODY_ID, buffer)
        return list(memoryview(buffer.int_buf()).cast("P"))

    def row_of(self, space: pymunk.Space, body: pymunk.Body) -> int:
        """Record index of ``body`` (the same in every copy built the same way)."""
        return self._ids(space).index(body.id)

    def read(self, env_ids=None) -> np.ndarray:
        """Refreshes ``records`` for the chosen spaces (all by default) and returns it."""
        ids = range(len(self._spaces)) if env_ids is None else env_ids
        each_body = pb.lib.cpSpaceEachBody
        for i in ids:
            buffer = self._read_buffers[i]
            array = buffer._float_arr
            array.num = 0
            each_body(self._spaces[i], _GET, self._read_jobs[i])
            if array.arr != self._pointers[i]:  # first read, or pymunk grew its buffer
                self._pointers[i] = array.arr
                self._views[i] = np.frombuffer(buffer.float_buf(), dtype=np.float64).reshape(-1, 6)
            self.records[i] = self._views[i]
        return self.records

    def replace(self, env_id: int, space: pymunk.Space) -> None:
        """Points slot ``env_id`` at a new space built like the old one."""
        self._space_objects[env_id] = space
        self._spaces[env_id] = space._space

    def write(self, env_id: int, records: np.ndarray) -> None:
        """Writes whole records [R, 6] into one space (public pymunk path; not hot)."""
        buffer = pb.Buffer()
        buffer.set_float_buf(np.ascontiguousarray(records, dtype=np.float64))
        pb.set_space_bodies(self._space_objects[env_id], ALL, buffer)
