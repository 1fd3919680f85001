"""How a trained reverse-time CVAE rolls out from sitting anchors, and its command line.

    python -m core prior-eval --weights RUN_DIR [--mocap DIR] [--rollouts 20]
        [--goal] [--json]

From each of the first ``rollouts`` sit anchors of the shipped list (``core/factory/anchors/
anchors.csv``, the real CMU frame and the one after it as history) the model proposes
5 x 30 frames back in time (chained ``propose_previous`` calls, 150 frames), seeded by
the rollout's index. With ``--goal`` every call carries a trajectory goal 3 m in front
of the anchor (the rollouts' "desired past"), as the tree rollouts use it.

Per rollout: diverged (non-finite, the pelvis below 0.15 m or above 1.3 m, the lowest
joint below -0.15 m or above 0.3 m), stood up (the earliest pelvis above 0.8 m), pelvis
floor travel, foot skating (``core.factory.metrics.foot_skate``, cm per frame) and the largest
bone-length drift. The summary sets them beside the real CMU motion's skating over the
150 frames before each anchor; travel and skating are over the rollouts that did not
diverge, the bone drift over every finite one (diverged by height or not, FK keeps the
bones).
"""

from __future__ import annotations

import json
import time

import numpy as np
import torch

DIVERGED_PELVIS = (0.15, 1.3)     # metres
DIVERGED_LOWEST = (-0.15, 0.3)
STOOD_PELVIS = 0.8
NODES = 5


def evaluate_rollouts(vae, dataset, rows, goal_distance: float | None = None) -> dict:
    """vae: a ``HumorVAE``; dataset: a ``MocapDataset``; rows: anchor rows (clip, frame)."""
    from core.factory.metrics.foot_skate import foot_skating
    from core.factory.prior.base import PoseHistory, TrajectoryGoal
    from core.factory.prior.humor.reverse_model import HumorReverseModel
    from core.skeleton import PARENTS, forward_kinematics

    model = HumorReverseModel(vae)
    by_clip = {c.info.clip: c for c in dataset.clips}
    results, real_skate = [], []
    start = time.perf_counter()
    for i, row in enumerate(rows):
        m = by_clip[row.clip].motion
        rot = torch.from_numpy(m.rotation_matrices()[row.frame:row.frame + 2]).float()[None]
        root = torch.from_numpy(m.root_translation[row.frame:row.frame + 2]).float()[None]
        offsets = torch.from_numpy(np.array(m.skeleton.offsets, dtype=np.float32))
        g = torch.Generator().manual_seed(i)
        history = PoseHistory(rot, root, offsets)
        goal = None
        if goal_distance is not None:
            j0, _ = forward_kinematics(rot[:, 0], root[:, 0], offsets)
            across = j0[0, 1] - j0[0, 2]          # right hip -> left hip
            facing = torch.stack([across[1], -across[0]])
            facing = facing / facing.norm()
            goal = TrajectoryGoal((root[0, 0, :2] + goal_distance * facing)[None], root[0, 0, :2])
        pieces_r, pieces_t = [], []
        for _ in range(NODES):
            p = model.propose_previous(history, goal, g, 1)
            pieces_r.insert(0, p.rotations)
            pieces_t.insert(0, p.root)
            history = PoseHistory(p.rotations[:, :2], p.root[:, :2], offsets)
        joints, _ = forward_kinematics(torch.cat(pieces_r, 1)[0].double(), torch.cat(pieces_t, 1)[0].double(),
                                       offsets.double())
        joints = joints.numpy()
        finite = bool(np.isfinite(joints).all())
        a = max(0, row.frame - NODES * 30)
        real_skate.append(foot_skating(m.joints()[a:row.frame + 1]))
        if not finite:
            results.append(dict(clip=row.clip, frame=row.frame, diverged=True, stood=False))
            continue
        pelvis, lowest = joints[:, 0, 2], joints[..., 2].min(-1)
        bones = np.linalg.norm(joints[:, 1:] - joints[:, list(PARENTS[1:])], axis=-1)
        results.append(dict(
            clip=row.clip, frame=row.frame,
            diverged=bool(pelvis.min() < DIVERGED_PELVIS[0] or pelvis.max() > DIVERGED_PELVIS[1]
                          or lowest.min() < DIVERGED_LOWEST[0] or lowest.max() > DIVERGED_LOWEST[1]),
            stood=bool(pelvis[0] > STOOD_PELVIS),
            travel_m=float(np.linalg.norm(joints[0, 0, :2] - joints[-1, 0, :2])),
            skate=float(foot_skating(joints)),
            bone_drift_m=float(np.abs(bones - np.linalg.norm(m.skeleton.offsets[1:], axis=-1)).max())))
    seconds = time.perf_counter() - start
    kept = [r for r in results if not r["diverged"]]
    return {"summary": {
        "rollouts": len(results), "goal_m": goal_distance,
        "diverged_share": 1 - len(kept) / max(1, len(results)),
        "stood_share": float(np.mean([r["stood"] for r in results])) if results else None,
        "travel_m_mean": float(np.mean([r["travel_m"] for r in kept])) if kept else None,
        "skate_cm_per_frame": float(np.mean([r["skate"] for r in kept])) if kept else None,
        "real_skate_before_anchor": float(np.mean(real_skate)) if real_skate else None,
        "bone_drift_max_m": float(max(finite)) if (finite := [r["bone_drift_m"] for r in results if "bone_drift_m" in r])
        else None,
        "seconds_per_rollout": seconds / max(1, len(results))}, "rollouts": results}
