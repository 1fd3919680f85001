"""The standing pose a generated motion starts from: a weights component.

Saved as ``start_pose`` in a weights folder (``python -m core train denoiser`` writes the
medoid of the training motions' first poses: ``core.factory.training.start_pose_medoid``).
"""

from __future__ import annotations

import os

import torch
from torch import nn

from core.motion.pose_state import pose_state_from_motion
from core.skeleton import FOOT_JOINTS, Skeleton, forward_kinematics
from core.weights_store import read_component


class StartPose(nn.Module):
    """(22, 3, 3) local rotations of a typical first frame (root facing +Y) and its
    lowest foot joint's height."""

    def __init__(self, rotations=None, foot_height=0.0):
        super().__init__()
        rot = torch.eye(3).repeat(22, 1, 1) if rotations is None else torch.as_tensor(rotations).float()
        self.register_buffer("rotations", rot)
        self.register_buffer("foot_height", torch.tensor(float(foot_height)))
        self.config = None

    def state(self, skeleton: Skeleton) -> torch.Tensor:
        """(336,) the start pose state for ``skeleton`` at the canonical origin."""
        rot = self.rotations.double()
        joints, _ = forward_kinematics(rot, torch.zeros(3, dtype=torch.float64), skeleton.offsets)
        root = torch.tensor([0.0, 0.0, float(self.foot_height) - float(joints[list(FOOT_JOINTS), 2].min())],
                            dtype=torch.float64)
        states = pose_state_from_motion(rot.expand(2, 22, 3, 3), root.expand(2, 3), skeleton.offsets, 30.0)
        return states[0].float()


def load_start_pose(directory: str | os.PathLike, name: str = "start_pose") -> StartPose:
    _, state = read_component(directory, name)
    return StartPose(state["rotations"], float(state["foot_height"]))
