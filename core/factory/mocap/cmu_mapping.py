"""The one place that says how CMU's BVH skeleton maps onto our 22 joints, and how its
axes and units become ours.

CMU ("MotionBuilder-friendly" BVH): Y up, centimetres, the T-pose facing +Z with the
subject's left at +X. Ours: Z up, metres, the rest T-pose facing +Y with the left at -X.
So a BVH vector (x, y, z) becomes (-x, z, y) / 100: a proper rotation (90 degrees about
X, then 180 degrees about Z) followed by the unit change.

Joint map (ours <- CMU). Every joint maps one to one except spine3, which CMU lacks: it
sits halfway between chest and neck with no rotation of its own, so the chest rotation
carries both, and the neck and collars land exactly where CMU has them. The toes
(``left_foot``/``right_foot``) are the foot's End Site. ``lButtock``/``rButtock``
(hip-to-thigh links) are skipped; their rotation channels are zero in every shared clip,
which ``motion_from_cmu_bvh`` checks.
"""

from __future__ import annotations

import numpy as np

# ours -> CMU joint name; None = interpolated (see above).
CMU_JOINT_FOR: dict[str, str | None] = {
    "pelvis": "hip",
    "left_hip": "lThigh",
    "right_hip": "rThigh",
    "spine1": "abdomen",
    "left_knee": "lShin",
    "right_knee": "rShin",
    "spine2": "chest",
    "left_ankle": "lFoot",
    "right_ankle": "rFoot",
    "spine3": None,
    "left_foot": "lFoot_end",
    "right_foot": "rFoot_end",
    "neck": "neck",
    "left_collar": "lCollar",
    "right_collar": "rCollar",
    "head": "head",
    "left_shoulder": "lShldr",
    "right_shoulder": "rShldr",
    "left_elbow": "lForeArm",
    "right_elbow": "rForeArm",
    "left_wrist": "lHand",
    "right_wrist": "rHand",
}

# spine3 = midpoint of these two (its rotation = the first's world rotation).
SPINE3_BETWEEN = ("chest", "neck")

# CMU joints that sit between two of ours; their rotations must be zero for FK to be exact.
SKIPPED_CMU_JOINTS = ("lButtock", "rButtock")

# BVH (Y up, facing +Z) -> ours (Z up, facing +Y).
AXES_FROM_BVH = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
METRES_PER_UNIT = 0.01  # CMU's files; any file's own unit is read from its skeleton (cmu.bvh_units)
