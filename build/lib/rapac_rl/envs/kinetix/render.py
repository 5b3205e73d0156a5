"""RGB-array rendering of a level state with PIL (no display needed).

Colours follow Kinetix: green is the agent's body, blue the goal, red deadly; other
dynamic bodies are light grey and static ones dark grey. Revolute joints are drawn as
small rings, thrusters as orange ticks pointing where they push.

Example:
    >>> from rapac_rl.envs.kinetix.builder import plan_scene
    >>> from rapac_rl.envs.kinetix.scene import load_scene
    >>> plan = plan_scene(load_scene("catapult"))
    >>> render_scene(plan, size=160).shape
    (160, 160, 3)
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from .batch import body_poses
from .builder import ScenePlan

VIEW = ((0.0, 5.0), (0.0, 5.0))  # world x and y range shown: the whole play area
BACKGROUND = (245, 245, 240)
ROLE_COLOURS = {1: (76, 175, 80), 2: (66, 133, 244), 3: (219, 68, 55)}
DYNAMIC_COLOUR = (170, 170, 170)
STATIC_COLOUR = (90, 90, 90)
JOINT_COLOUR = (30, 30, 30)
THRUSTER_COLOUR = (255, 152, 0)


def _rot(angle: np.ndarray, v: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], -1)


def render_scene(plan: ScenePlan, state: np.ndarray | None = None, size: int = 200,
                 supersample: int = 3) -> np.ndarray:
    """Draws one copy of a level.

    Args:
        plan: the level (``env.sim.plan`` or :func:`~.builder.plan_scene`).
        state: physical state [D, 6] (``env.get_physics_state()[i]``); the start state
            if omitted.
        size: output width and height in pixels.
        supersample: draw this many times larger and downsample (anti-aliasing).

    Returns:
        uint8 array [size, size, 3].
    """
    if state is None:
        state = np.concatenate([plan.dynamic_pose, np.zeros((plan.num_dynamic, 3))], axis=1)
    poses = body_poses(plan, np.asarray(state, dtype=np.float64)[None])
    position, angle = poses["position"][0], poses["angle"][0]
    px = size * supersample
    (x0, x1), (y0, y1) = VIEW
    scale = px / (x1 - x0)

    def to_px(p: np.ndarray) -> list[tuple[float, float]]:
        p = np.atleast_2d(p)
        return [(float((x - x0) * scale), float(px - (y - y0) * scale)) for x, y in p]

    image = Image.new("RGB", (px, px), BACKGROUND)
    draw = ImageDraw.Draw(image)
    scene = plan.scene
    # static bodies first, so that moving ones are drawn on top of walls and floor
    order = sorted(range(len(scene.bodies)), key=lambda i: not scene.bodies[i].static)
    for i in order:
        b = scene.bodies[i]
        colour = ROLE_COLOURS.get(b.role, STATIC_COLOUR if b.static else DYNAMIC_COLOUR)
        if b.kind == "circle":
            (cx, cy), = to_px(position[i])
            r = b.radius * scale
            draw.ellipse([cx - r, cy - r, cx + r, cy + r], fill=colour, outline=JOINT_COLOUR,
                         width=supersample)
            edge = to_px(position[i] + _rot(angle[i], np.array([b.radius, 0.0])))[0]
            draw.line([(cx, cy), edge], fill=JOINT_COLOUR, width=supersample)
        else:
            corners = position[i] + _rot(angle[i], np.asarray(b.vertices))
            draw.polygon(to_px(corners), fill=colour, outline=JOINT_COLOUR, width=supersample)
    for j in scene.joints:
        if j.fixed:
            continue
        (cx, cy), = to_px(position[j.a] + _rot(angle[j.a], np.asarray(j.anchor_a)))
        r = 2.5 * supersample
        draw.ellipse([cx - r, cy - r, cx + r, cy + r], outline=JOINT_COLOUR, width=supersample)
    for t in scene.thrusters:
        start = position[t.body] + _rot(angle[t.body], np.asarray(t.anchor))
        # the exhaust points away from the direction of push
        tail = start - 0.15 * _rot(angle[t.body] + t.rotation, np.array([1.0, 0.0]))
        draw.line(to_px(np.stack([start, tail])), fill=THRUSTER_COLOUR, width=2 * supersample)
    image = image.resize((size, size), Image.LANCZOS)
    return np.asarray(image)


def contact_sheet(images: list[np.ndarray], labels: list[str], columns: int = 4) -> np.ndarray:
    """Tiles equally sized images into a grid with a caption under each."""
    h, w = images[0].shape[:2]
    caption = 14
    rows = -(-len(images) // columns)
    sheet = Image.new("RGB", (columns * w, rows * (h + caption)), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for k, (img, label) in enumerate(zip(images, labels)):
        x, y = (k % columns) * w, (k // columns) * (h + caption)
        sheet.paste(Image.fromarray(img), (x, y))
        draw.text((x + 4, y + h + 1), label, fill=(0, 0, 0))
    return np.asarray(sheet)

