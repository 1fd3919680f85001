"""Ranking a lift by its hands (``core.generate.hands``): both on the object, from opposite sides."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from core.generate.hands import SAME_SIDE_M, hands_penalty, last_wrists, wrist_terms
from core.motion.motion import Motion
from core.objects.point_cloud import sample_surface_points
from core.skeleton import Skeleton


def rest_motion(frames: int = 5, shift=(0.0, 0.0, 0.0)) -> Motion:
    rot = np.zeros((frames, 22, 4))
    rot[..., 0] = 1.0
    root = np.tile(np.array([0.0, 0.0, 0.95]) + np.asarray(shift), (frames, 1))
    return Motion(rot, root, Skeleton.template())


def box_between(wrists: np.ndarray, depth: float = 0.3, height: float = 0.3) -> trimesh.Trimesh:
    """A box whose two side faces lie at the two wrists (the rest pose: arms out)."""
    lo = wrists.min(0) - [0.0, depth / 2, height / 2]
    hi = wrists.max(0) + [0.0, depth / 2, height / 2]
    lo[0], hi[0] = wrists[:, 0].min(), wrists[:, 0].max()
    mesh = trimesh.creation.box(extents=hi - lo)
    mesh.apply_translation((lo + hi) / 2)
    return mesh


def points_of(mesh) -> np.ndarray:
    return np.asarray(sample_surface_points(mesh.vertices, mesh.faces, 3000, seed=0), np.float64)


def test_wrists_are_read_from_the_last_frame():
    motion = rest_motion()
    wrists = last_wrists([motion])[0]
    joints = motion.joints()[-1]
    np.testing.assert_allclose(wrists, joints[[20, 21]], atol=1e-9)
    assert wrists[0, 0] * wrists[1, 0] < 0          # left and right of the body


def test_wrists_on_two_sides_hold_the_box_and_on_one_side_do_not():
    wrists = last_wrists([rest_motion()])[0]
    points = points_of(box_between(wrists))
    gaps, held = wrist_terms(wrists[None], points)
    assert gaps.max() < 0.02 and held[0]
    # both hands on the box's front face, side by side: touching, not holding
    front = np.array([[-0.1, -0.15, 0.0], [0.1, -0.15, 0.0]]) + points.mean(0)
    gaps, held = wrist_terms(front[None], points)
    assert gaps.max() < 0.03 and not held[0]
    # both hands together on top (a handle): held
    top = np.array([[-0.03, 0.0, 0.0], [0.03, 0.0, 0.0]]) + [0, 0, points[:, 2].max()] + [*points.mean(0)[:2], 0]
    assert wrist_terms(top[None], points)[1][0]


def test_the_penalty_ranks_the_candidate_that_holds_it_first():
    holds, beside = rest_motion(), rest_motion(shift=(0.0, 0.4, 0.0))
    mesh = box_between(last_wrists([holds])[0])
    penalty = hands_penalty([holds, beside], mesh.vertices, mesh.faces, "lift", 1000.0, 0.03)
    assert penalty[0] == 0.0 and penalty[1] > 1000.0 * SAME_SIDE_M ** 2
    assert not hands_penalty([holds, beside], mesh.vertices, mesh.faces, "sit", 1000.0, 0.03).any()
    assert not hands_penalty([holds, beside], mesh.vertices, mesh.faces, "lift", 0.0, 0.03).any()
    # per wrist: (gap - tolerance)^2, summed
    gaps, _ = wrist_terms(last_wrists([beside]), points_of(mesh))
    assert penalty[1] == pytest.approx(1000.0 * (np.maximum(gaps - 0.03, 0) ** 2).sum(), rel=1e-9)
