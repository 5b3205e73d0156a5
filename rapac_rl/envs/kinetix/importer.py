"""Reads a Kinetix level file (``env_state`` JSON) into a :class:`~.scene.Scene`.

The package ships the 12 scenes it produced; regenerate them from the reference files
with ``python -m rapac_rl.cli.kinetix_levels /path/to/kinetix/levels``.

Example:
    >>> from pathlib import Path
    >>> levels = Path("/work/shared/kinetix/levels")
    >>> scene = import_kinetix_level(levels / "catapult.json") if levels.exists() else None
"""

from __future__ import annotations

import json
from pathlib import Path

from .scene import SCENE_DIR, Body, Joint, Motor, Scene, Thruster, save_scene

NUM_POLYGONS = 12  # circles follow the polygons in Kinetix's global shape index
#: The gravity Kinetix runs every level with: its loader (``kinetix.util.saving``) keeps its
#: empty scene's default and ignores a file's ``gravity`` (h17_unicycle's file says -1.2).
KINETIX_GRAVITY = (0.0, -9.81)


def _num(x: float) -> float:
    """Seven significant digits: exact enough for the physics, short enough to read."""
    return float(f"{float(x):.7g}")


def _vec(d: dict) -> tuple[float, float]:
    return (_num(d["0"]), _num(d["1"]))


def _body(shape: dict, kind: str) -> Body:
    inv_m, inv_i = shape["inverse_mass"], shape["inverse_inertia"]
    vertices = ()
    if kind == "polygon":
        vertices = tuple(_vec(shape["vertices"][str(k)]) for k in range(shape["n_vertices"]))
    return Body(
        kind=kind,
        position=_vec(shape["position"]),
        rotation=_num(shape["rotation"]),
        mass=_num(1.0 / inv_m) if inv_m else 0.0,
        inertia=_num(1.0 / inv_i) if inv_m and inv_i else 0.0,
        friction=_num(shape["friction"]),
        restitution=_num(shape["restitution"]),
        collision_mode=int(shape["collision_mode"]),
        role=int(shape["role"]),
        vertices=vertices,
        radius=_num(shape["radius"]) if kind == "circle" else 0.0,
    )


def _items(x) -> list:
    """Kinetix stores arrays either as lists or as dicts keyed "0", "1", ...."""
    return list(x) if isinstance(x, list) else [x[str(k)] for k in range(len(x))]


def import_kinetix_level(path: str | Path, name: str | None = None) -> Scene:
    """Builds the scene of one Kinetix level file; inactive (padding) slots are dropped.

    The scene is the level as Kinetix runs it: like Kinetix's own loader, this reads neither
    the file's gravity (:data:`KINETIX_GRAVITY`) nor its stored collision matrix (the pairs
    that may collide follow from the joints; see :meth:`~.scene.Scene.collision_matrix`).
    """
    path = Path(path)
    state = json.loads(path.read_text())["env_state"]
    shapes = [(s, "polygon") for s in _items(state["polygon"])]
    shapes += [(s, "circle") for s in _items(state["circle"])]
    kinetix_indices = [k for k, (s, _) in enumerate(shapes) if s["active"]]
    index = {k: i for i, k in enumerate(kinetix_indices)}
    bodies = [_body(*shapes[k]) for k in kinetix_indices]

    joints = []
    for j in _items(state["joint"]):
        if not j["active"]:
            continue
        fixed = bool(j["is_fixed_joint"])
        limits = None
        if j["motor_has_joint_limits"] and not fixed:
            limits = (_num(j["min_rotation"]), _num(j["max_rotation"]))
        motor = None
        if j["motor_on"] and not fixed:
            motor = Motor(_num(j["motor_speed"]), _num(j["motor_power"]), int(j["motor_binding"]))
        joints.append(Joint(
            a=index[j["a_index"]], b=index[j["b_index"]],
            anchor_a=_vec(j["a_relative_pos"]), anchor_b=_vec(j["b_relative_pos"]),
            fixed=fixed, rotation=_num(j["rotation"]), limits=limits, motor=motor,
        ))

    thrusters = [
        Thruster(body=index[t["object_index"]], anchor=_vec(t["relative_position"]),
                 rotation=_num(t["rotation"]), power=_num(t["power"]),
                 binding=int(t["thruster_binding"]))
        for t in _items(state["thruster"]) if t["active"]
    ]
    return Scene(
        name=name or path.stem,
        gravity=KINETIX_GRAVITY,
        bodies=tuple(bodies),
        joints=tuple(joints),
        thrusters=tuple(thrusters),
        kinetix_indices=tuple(kinetix_indices),
    )


def regenerate_scenes(source_dir: str | Path, out_dir: str | Path = SCENE_DIR) -> list[Path]:
    """Re-imports every ``<level>.json`` of ``source_dir`` into ``out_dir``; returns the files."""
    from . import LEVELS

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for level in LEVELS:
        scene = import_kinetix_level(Path(source_dir) / f"{level}.json", name=level)
        save_scene(scene, out_dir / f"{level}.json")
        written.append(out_dir / f"{level}.json")
    return written
