"""NIFTY's 22-joint layout as plain data (no core, no torch).

The names and parents are a copy of ``core.skeleton``'s, kept here so that detecting a
rig while drawing the panel never imports torch; tests/addon/test_retarget.py asserts that the
copy equals core's.
"""

from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)
PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)
JOINT_INDEX = {n: i for i, n in enumerate(JOINT_NAMES)}

# Joints a bone map must cover: the legs, the arms down to the elbows, and something
# above the pelvis to tell up from down.
REQUIRED_JOINTS = (
    "pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
)
UPPER_BODY_JOINTS = ("head", "neck", "spine3", "spine2", "spine1")

# The child that defines each joint's rest bone direction (-1: a leaf, which keeps its
# parent's rest alignment). The pelvis and spine3 have several children; the spine's
# continuation is used.
PRIMARY_CHILD: tuple[int, ...] = tuple(
    {0: 3, 9: 12}.get(j, next((c for c in range(22) if PARENTS[c] == j), -1)) for j in range(22)
)
