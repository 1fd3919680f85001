"""Body-surface markers for the field: they follow the skinned body, and the field's
pose points carry them after the 23 joints."""

from __future__ import annotations

import numpy as np
import torch

from core.body.skinning import skin
from core.body.template import load_body_shape
from core.field.markers import default_markers
from core.field.model import FieldConfig, InteractionField
from core.field.pose import ROOT_POINT, simplified_last_pose
from core.motion.pose_state import pose_state_from_motion
from core.rotations import matrix_from_axis_angle
from core.skeleton import JOINT_INDEX, NUM_JOINTS, Skeleton, forward_kinematics


def seated_rotations() -> np.ndarray:
    rot = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    for side in ("left", "right"):
        rot[JOINT_INDEX[f"{side}_hip"]] = matrix_from_axis_angle(np.array([1.5, 0.0, 0.0]))
        rot[JOINT_INDEX[f"{side}_knee"]] = matrix_from_axis_angle(np.array([-1.5, 0.0, 0.0]))
    rot[JOINT_INDEX["spine1"]] = matrix_from_axis_angle(np.array([0.2, 0.0, 0.3]))
    return rot


def test_markers_are_deterministic_and_follow_the_skinned_surface():
    m = default_markers(32)
    assert m.count == 32 and len(set(m.vertex.tolist())) == 32
    assert default_markers(32) is m
    body = load_body_shape()
    rot = seated_rotations()
    root = body.rest_joints[0] + np.array([0.1, -0.2, -0.4])
    skinned, _ = skin(*body.tensors, torch.from_numpy(rot)[None], torch.from_numpy(root)[None])
    joints, world = forward_kinematics(torch.from_numpy(rot)[None], torch.from_numpy(root)[None],
                                       torch.from_numpy(np.array(body.skeleton.offsets)))
    markers = m.positions(joints, world)[0].numpy()
    err = np.linalg.norm(markers - skinned[0].numpy()[m.vertex], axis=1)
    assert err.max() < 0.03, err.max()     # rigid attachment vs blended skinning (weights >= 0.9)
    assert np.median(err) < 0.01


def test_pose_points_carry_markers_after_the_root():
    skel = Skeleton.template()
    frames = 4
    rot = np.tile(seated_rotations(), (frames, 1, 1, 1))
    root = np.tile([0.0, 0.0, 0.5], (frames, 1))
    offsets = torch.from_numpy(np.array(skel.offsets))[None]
    states = pose_state_from_motion(torch.from_numpy(rot)[None], torch.from_numpy(root)[None], offsets, 30.0)
    plain = simplified_last_pose(states.double(), offsets, markers=0)
    marked = simplified_last_pose(states.double(), offsets, markers=16)
    assert plain.shape == (1, 23, 3) and marked.shape == (1, 39, 3)
    torch.testing.assert_close(marked[:, :23], plain)
    torch.testing.assert_close(marked[:, ROOT_POINT], torch.tensor([[0.0, 0.0, 0.5]], dtype=marked.dtype), atol=1e-6, rtol=0)
    field = InteractionField(FieldConfig(d_model=32, layers=1, markers=16, local=True))
    assert field.predict(marked.float(), torch.randn(1, 300, 3)).shape == (1, 39, 3)
