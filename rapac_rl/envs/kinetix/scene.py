"""The scene model: rigid bodies, joints, thrusters and gravity of one Kinetix level.

A scene is plain data (frozen dataclasses) that round-trips through a compact JSON file
(one line per body, joint or thruster). It knows nothing of pymunk; see
:mod:`rapac_rl.envs.kinetix.builder` for the simulation and
:mod:`rapac_rl.envs.kinetix.importer` for reading Kinetix's own level files.

Example:
    >>> from rapac_rl.envs.kinetix.scene import load_scene
    >>> scene = load_scene("cartpole_thrust")
    >>> [b.role for b in scene.bodies].count(Role.GREEN)
    1
    >>> scene.thruster_bindings
    (0, 1)
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from enum import IntEnum
from pathlib import Path

SCENE_DIR = Path(__file__).with_name("scenes")


class Role(IntEnum):
    """What touching a body means for the green (agent) body."""

    NEUTRAL = 0
    GREEN = 1
    BLUE = 2
    RED = 3


class CollisionMode(IntEnum):
    """Kinetix collision modes: ``ONLY_MODE_2`` bodies collide only with ``EVERYTHING`` ones."""

    ONLY_MODE_2 = 0
    NORMAL = 1
    EVERYTHING = 2


Vec = tuple[float, float]


@dataclass(frozen=True)
class Body:
    """One rigid shape (a Kinetix polygon or circle) with its own mass properties.

    ``position`` is the world position of the centroid, ``vertices`` are in the local
    frame (world = position + R(rotation) v). ``mass == 0`` marks a static body.
    """

    kind: str  # "polygon" or "circle"
    position: Vec
    rotation: float
    mass: float
    inertia: float
    friction: float
    restitution: float
    collision_mode: int
    role: int
    vertices: tuple[Vec, ...] = ()
    radius: float = 0.0

    @property
    def static(self) -> bool:
        return self.mass == 0.0


@dataclass(frozen=True)
class Motor:
    """Kinetix motor of a revolute joint: drives ``w_b - w_a`` toward ``speed * action * 6``."""

    speed: float
    power: float
    binding: int  # action entry 0..3


@dataclass(frozen=True)
class Joint:
    """A revolute (or, with ``fixed``, welded) joint between bodies ``a`` and ``b``.

    Anchors are in each body's local frame. ``rotation`` is the reference of
    ``rot_b - rot_a``; ``limits`` (min, max) bound ``rot_b - rot_a - rotation``.
    """

    a: int
    b: int
    anchor_a: Vec
    anchor_b: Vec
    fixed: bool = False
    rotation: float = 0.0
    limits: Vec | None = None
    motor: Motor | None = None


@dataclass(frozen=True)
class Thruster:
    """Pushes ``body`` with force ``power * 10 * action`` along ``rotation + body rotation``."""

    body: int
    anchor: Vec
    rotation: float
    power: float
    binding: int  # thruster entry 0..1 (action entry 4 + binding)


@dataclass(frozen=True)
class Scene:
    """A whole level: bodies (indexed by position in ``bodies``), joints, thrusters, gravity.

    Bodies linked by joints (transitively) never collide.
    """

    name: str
    gravity: Vec
    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...] = ()
    thrusters: tuple[Thruster, ...] = ()
    kinetix_indices: tuple[int, ...] = field(default=(), compare=False)

    @property
    def motor_bindings(self) -> tuple[int, ...]:
        """Sorted motor action entries (0..3) some joint listens to."""
        return tuple(sorted({j.motor.binding for j in self.joints if j.motor is not None}))

    @property
    def thruster_bindings(self) -> tuple[int, ...]:
        """Sorted thruster entries (0..1; action entry ``4 + k``) some thruster listens to."""
        return tuple(sorted({t.binding for t in self.thrusters}))

    def role_indices(self, role: Role) -> list[int]:
        return [i for i, b in enumerate(self.bodies) if b.role == role]

    def collision_matrix(self) -> list[list[bool]]:
        """Kinetix's pair matrix: True where two bodies may collide (modes aside).

        As Kinetix's level loader computes it, from the joints alone: a level file's stored
        matrix is not read.
        """
        linked = components(len(self.bodies), [(j.a, j.b) for j in self.joints])
        n = len(self.bodies)
        return [[i != k and linked[i] != linked[k] for k in range(n)] for i in range(n)]

    def to_json(self) -> str:
        """Compact readable JSON: one line per body, joint and thruster."""
        lines = ["{", f'  "name": {json.dumps(self.name)},', f'  "gravity": {list(self.gravity)},']
        lists = {
            "kinetix_indices": [json.dumps(list(self.kinetix_indices))],
            "bodies": [_line(b) for b in self.bodies],
            "joints": [_line(j) for j in self.joints],
            "thrusters": [_line(t) for t in self.thrusters],
        }
        for n, (key, rows) in enumerate(lists.items()):
            end = "," if n < len(lists) - 1 else ""
            if key == "kinetix_indices":
                lines.append(f'  "{key}": {rows[0]}{end}')
                continue
            lines.append(f'  "{key}": [')
            lines += [f"    {r}," for r in rows[:-1]] + [f"    {r}" for r in rows[-1:]]
            lines.append(f"  ]{end}")
        return "\n".join(lines + ["}", ""])

    @classmethod
    def from_dict(cls, d: dict) -> Scene:
        def body(b: dict) -> Body:
            return Body(**{**b, "position": tuple(b["position"]),
                           "vertices": tuple(tuple(v) for v in b.get("vertices", ()))})

        def joint(j: dict) -> Joint:
            return Joint(**{**j, "anchor_a": tuple(j["anchor_a"]), "anchor_b": tuple(j["anchor_b"]),
                            "limits": tuple(j["limits"]) if j.get("limits") else None,
                            "motor": Motor(**j["motor"]) if j.get("motor") else None})

        def thruster(t: dict) -> Thruster:
            return Thruster(**{**t, "anchor": tuple(t["anchor"])})

        return cls(
            name=d["name"],
            gravity=tuple(d["gravity"]),
            bodies=tuple(body(b) for b in d["bodies"]),
            joints=tuple(joint(j) for j in d.get("joints", ())),
            thrusters=tuple(thruster(t) for t in d.get("thrusters", ())),
            kinetix_indices=tuple(d.get("kinetix_indices", ())),
        )


def _line(item) -> str:
    """One JSON line per item, leaving out fields that hold their default."""
    values = asdict(item)
    d = {f.name: values[f.name] for f in fields(item) if getattr(item, f.name) != f.default}
    return json.dumps(d, separators=(", ", ": "))


def components(n: int, pairs: list[tuple[int, int]]) -> list[int]:
    """Connected-component label (0, 1, ... in order of first member) of each of n items."""
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, k in pairs:
        ri, rk = find(i), find(k)
        parent[max(ri, rk)] = min(ri, rk)
    roots = sorted({find(i) for i in range(n)})
    return [roots.index(find(i)) for i in range(n)]


def load_scene(level: str | Path) -> Scene:
    """Reads a scene file: a level name (shipped in the package) or a path."""
    path = Path(level)
    if path.suffix != ".json":
        path = SCENE_DIR / f"{level}.json"
    return Scene.from_dict(json.loads(path.read_text()))


def save_scene(scene: Scene, path: str | Path) -> None:
    Path(path).write_text(scene.to_json())
