"""Tipped-over frames: where the body is not upright in a way people never are.

A frame is tipped when the torso (pelvis to head) and the legs (mid-hips to mid-ankles)
both lean more than ``TIPPED_DEG`` from the vertical: the whole body lies in the air.
Bending over to lift a box tilts the torso but not the legs; sitting tilts neither far.
Real motion never does it: on 400 motions each of the sit and lift datasets (CMU poses
throughout) the larger of the two leans, frame by frame, never exceeds 40 degrees. A
denoiser whose root rotation collapses does it for a few frames (``core.motion.pose_state``).
"""

from __future__ import annotations

import numpy as np

from core.skeleton import JOINT_INDEX

TIPPED_DEG = 60.0


def _lean_deg(vectors: np.ndarray, down: bool) -> np.ndarray:
    z = -vectors[..., 2] if down else vectors[..., 2]
    return np.degrees(np.arccos(np.clip(z / np.maximum(np.linalg.norm(vectors, axis=-1), 1e-9), -1.0, 1.0)))


def body_leans(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, 22, 3) joints, Z up -> the torso's and the legs' lean from the vertical per
    frame, degrees, each (F,)."""
    j = np.asarray(joints, dtype=np.float64)
    torso = j[:, JOINT_INDEX["head"]] - j[:, JOINT_INDEX["pelvis"]]
    hips = 0.5 * (j[:, JOINT_INDEX["left_hip"]] + j[:, JOINT_INDEX["right_hip"]])
    ankles = 0.5 * (j[:, JOINT_INDEX["left_ankle"]] + j[:, JOINT_INDEX["right_ankle"]])
    return _lean_deg(torso, down=False), _lean_deg(ankles - hips, down=True)


def tipped_frames(joints: np.ndarray, limit_deg: float = TIPPED_DEG) -> int:
    """How many frames of (F, 22, 3) joints have torso and legs both leaning over ``limit_deg``."""
    torso, legs = body_leans(joints)
    return int(np.sum(np.minimum(torso, legs) > limit_deg))
