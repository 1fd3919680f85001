"""The demo's picture: generated motions as stick figures over time, from above and
from the side, with the object's outline (no matplotlib: a raster canvas)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.motion.motion import Motion
from core.factory.pictures.library_sheet import write_png
from core.factory.pictures.raster import Canvas
from core.skeleton import PARENTS

_PANEL = 420
_FIGURE_COLOUR = (40, 90, 200)
_PATH_COLOUR = (220, 80, 40)
_OBJECT_COLOUR = (120, 120, 120)


def _panel(joints: np.ndarray, obj_vertices: np.ndarray, axes: tuple[int, int], every: int) -> np.ndarray:
    """One view: joints (F, 22, 3) and points on the object (P, 3), both world metres;
    axes picks the two world axes drawn (0 = x, 1 = y, 2 = z)."""
    a, b = axes
    pts = np.concatenate([joints.reshape(-1, 3), obj_vertices])
    lo, hi = pts[:, [a, b]].min(0), pts[:, [a, b]].max(0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.1 + 0.1
    canvas = Canvas(_PANEL, _PANEL, (centre[0] - half, centre[0] + half), (centre[1] - half, centre[1] + half))
    canvas.dots(obj_vertices[:, a], obj_vertices[:, b], _OBJECT_COLOUR, 1)
    canvas.line(joints[:, 0, a], joints[:, 0, b], _PATH_COLOUR, 1)
    frames = list(range(0, len(joints), every)) + [len(joints) - 1]
    for i, f in enumerate(frames):
        shade = 0.35 + 0.65 * i / max(len(frames) - 1, 1)
        colour = tuple(int(255 - (255 - c) * shade) for c in _FIGURE_COLOUR)
        for j in range(1, len(PARENTS)):
            p = PARENTS[j]
            canvas.line([joints[f, p, a], joints[f, j, a]], [joints[f, p, b], joints[f, j, b]], colour, 0)
    return canvas.img


def write_motion_picture(path: str | Path, motions: list[tuple[str, Motion, np.ndarray, np.ndarray]], every: int = 25) -> None:
    """A PNG with one row per (title, motion, object vertices, faces): top and side view."""
    from core.objects import sample_surface_points

    rows = []
    for _, motion, obj_vertices, obj_faces in motions:
        joints = motion.joints()
        vertices = sample_surface_points(obj_vertices, obj_faces, 3000, seed=0)
        top = _panel(joints, vertices, (0, 1), every)
        side = _panel(joints, vertices, (0, 2), every)
        rows.append(np.concatenate([top, np.full((_PANEL, 6, 3), 255, np.uint8), side], axis=1))
    write_png(path, np.ascontiguousarray(np.concatenate(rows, axis=0)))
