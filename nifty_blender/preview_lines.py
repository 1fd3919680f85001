"""What the viewport preview draws: a generation's candidates (:class:`PreviewData`) and
their line geometry (numpy only, so it is tested without a GPU): ghost skeletons every
:data:`GHOST_EVERY` frames plus the last frame, each candidate's root path on the floor,
the chosen candidate highlighted, and the target's front as an arrow."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

GHOST_EVERY = 30          # frames between ghost skeletons (1 s at 30 fps)

# RGBA and line widths (pixels): the chosen candidate stands out, the others recede.
COLOR_CHOSEN = (1.0, 0.55, 0.1, 0.95)
COLOR_OTHER = (0.55, 0.7, 0.95, 0.35)
COLOR_ARROW = (0.2, 0.9, 0.3, 0.95)
WIDTH_CHOSEN, WIDTH_OTHER, WIDTH_ARROW = 3.0, 1.5, 4.0
PATH_LIFT_M = 0.005       # the root path floats this far above the lowest foot (no z-fighting)


@dataclass
class PreviewData:
    """One generation's candidates, as drawn. joints (C, F, 22, 3) float32 world metres;
    scores (C,) lower is better; chosen: the highlighted candidate."""

    action: str
    target_name: str
    armature_name: str
    joints: np.ndarray
    parents: tuple[int, ...]
    scores: np.ndarray
    best: int
    chosen: int
    seed: int
    arrow: tuple[np.ndarray, np.ndarray] | None = None
    job: object = field(default=None, repr=False)  # the GenerationJob (Apply Candidate keys from it)

    @property
    def num_candidates(self) -> int:
        return int(self.joints.shape[0])


def candidate_joints(result) -> np.ndarray:
    """(C, F, 22, 3) float32 world joint positions of a generation's candidates (30 fps).
    Candidates shorter than the longest (a stand-in generator's clips can be) are padded
    at the start with their first pose, so all end together at the contact."""
    joints = [np.asarray(m.joints(), dtype=np.float32) for m in result.motions]
    frames = max(len(j) for j in joints)
    return np.stack([np.pad(j, ((frames - len(j), 0), (0, 0), (0, 0)), mode="edge") for j in joints])


def ghost_frames(num_frames: int, every: int = GHOST_EVERY) -> np.ndarray:
    """(G,) frame indices of the ghost skeletons: 0, every, 2 every, ... and the last."""
    if num_frames <= 0:
        return np.zeros(0, dtype=np.int64)
    frames = np.arange(0, num_frames, max(1, int(every)))
    if frames[-1] != num_frames - 1:
        frames = np.append(frames, num_frames - 1)
    return frames


def bone_segments(poses: np.ndarray, parents) -> np.ndarray:
    """Line-list vertices of skeletons: poses (..., J, 3) -> (N * B * 2, 3) float32, each
    bone (parent -> joint, B = joints with a parent) as two consecutive vertices."""
    poses = np.asarray(poses, dtype=np.float32)
    parents = np.asarray(parents)
    child = np.flatnonzero(parents >= 0)
    flat = poses.reshape(-1, poses.shape[-2], 3)
    seg = np.stack([flat[:, parents[child]], flat[:, child]], axis=2)  # (N, B, 2, 3)
    return seg.reshape(-1, 3)


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """(P, 3) points -> (2 (P - 1), 3) float32 line-list vertices of the polyline."""
    points = np.asarray(points, dtype=np.float32)
    if len(points) < 2:
        return np.zeros((0, 3), dtype=np.float32)
    return np.stack([points[:-1], points[1:]], axis=1).reshape(-1, 3)


def root_path(joints: np.ndarray) -> np.ndarray:
    """(F, 22, 3) joints -> (F, 3) the pelvis path on the floor (at the motion's lowest
    joint, lifted a little)."""
    joints = np.asarray(joints, dtype=np.float32)
    path = joints[:, 0].copy()
    path[:, 2] = joints[..., 2].min() + PATH_LIFT_M
    return path


def arrow_segments(start, end, head: float = 0.15) -> np.ndarray:
    """(6, 3) float32 line-list vertices of an arrow: the shaft and two barbs, in the
    horizontal plane."""
    start = np.asarray(start, dtype=np.float32)
    end = np.asarray(end, dtype=np.float32)
    d = end - start
    d[2] = 0.0
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        return np.zeros((0, 3), dtype=np.float32)
    d /= n
    side = np.array([-d[1], d[0], 0.0], dtype=np.float32)
    size = min(head, 0.5 * n)
    barbs = [end - size * (d + 0.6 * side), end - size * (d - 0.6 * side)]
    return np.array([start, end, end, barbs[0], end, barbs[1]], dtype=np.float32)


@dataclass(frozen=True)
class DrawItem:
    vertices: np.ndarray   # (2 N, 3) float32 line list
    color: tuple
    width: float


def draw_items(data: PreviewData, every: int = GHOST_EVERY) -> list[DrawItem]:
    """Everything the viewport draws for ``data``: per candidate its ghosts and root
    path (the chosen one last, on top), then the front arrow."""
    items = []
    order = [c for c in range(data.num_candidates) if c != data.chosen] + [data.chosen]
    for c in order:
        joints = data.joints[c]
        color, width = (COLOR_CHOSEN, WIDTH_CHOSEN) if c == data.chosen else (COLOR_OTHER, WIDTH_OTHER)
        ghosts = bone_segments(joints[ghost_frames(len(joints), every)], data.parents)
        items.append(DrawItem(ghosts, color, width))
        items.append(DrawItem(polyline_segments(root_path(joints)), color, width))
    if data.arrow is not None:
        arrow = arrow_segments(*data.arrow)
        if len(arrow):
            items.append(DrawItem(arrow, COLOR_ARROW, WIDTH_ARROW))
    return [i for i in items if len(i.vertices)]

