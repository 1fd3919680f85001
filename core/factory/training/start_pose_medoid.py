"""The start pose a weights folder ships: the medoid of the training motions' first poses."""

from __future__ import annotations

import numpy as np
import torch

from core.diffusion.start_pose import StartPose
from core.motion.pose_state import rotations_from_pose_state
from core.skeleton import FOOT_JOINTS

MEDOID_SAMPLE = 2000  # first poses compared pairwise for the default start pose


def start_pose_from_shard(shard) -> StartPose:
    """The medoid of the training motions' first poses (by joint positions); of a
    seeded sample of ``MEDOID_SAMPLE`` of them for a large dataset (all pairs)."""
    n = len(shard)
    rows = np.arange(n)
    if n > MEDOID_SAMPLE:
        rows = np.sort(np.random.default_rng(0).choice(n, MEDOID_SAMPLE, replace=False))
    first = np.asarray(shard.states[rows, 0])
    pos = first[:, :66].reshape(len(rows), 22, 3)
    flat = pos.reshape(len(rows), -1)
    d = ((flat[:, None] - flat[None]) ** 2).sum(-1)
    i = int(np.argmin(d.sum(1)))
    rot = rotations_from_pose_state(torch.from_numpy(first[i][None]).double())[0]
    return StartPose(rot.float(), float(pos[i, list(FOOT_JOINTS), 2].min()))
