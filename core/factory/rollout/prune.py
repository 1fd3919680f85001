"""PruneCheck: is a proposed 30-frame node (played in the object's frame) acceptable?

Reasons, checked in this order (the first that applies is recorded):

* ``floor``: a joint goes more than ``floor_tolerance`` below the floor.
* ``floating``: for ``float_frames`` consecutive frames the lowest joint is more than
  ``float_height`` above the floor while nothing rests on the object.
* ``collision``: the body goes into the object: where the body lands (the node next to
  the anchor) the capsule body, by more than ``landing_tolerance`` beyond what the
  anchor pose itself sinks into its fitted object (``landing_allowance``: the seat is
  fitted to the body surface, which the capsules overshoot; the hands of a lift
  excepted: they grasp). The allowance is forgiven only to a capsule point within
  ``allowance_reach`` of where the anchor has it: forgiven anywhere, it let a person
  walk through the seat's front edge in the first frames of the landing node.
  Elsewhere the joint spheres, by more than ``sphere_tolerance``, or the capsule body,
  by more than ``approach_tolerance`` (the spheres leave gaps along the limbs).
* ``unnatural``: a joint limit is broken: a knee bent forwards (hyperextended) by more
  than ``knee_limit`` rad about its lateral axis (one real CMU frame in 200,000 does),
  or the torso upside down; or the motion jumps (a joint moves faster than
  ``max_joint_speed``), which a bad blend would do.
* ``unlikely``: the model's own mismatch cost is above ``max_cost`` (low likelihood
  under the prior).
* ``stationary``: away from the anchor's node, the pelvis travels less than
  ``min_travel`` over the node (the person stands still for a second or more).
* ``skating``: away from the anchor's node, a toe on the floor slides: either toe's
  foot skating over the node (the paper's measure, ``core.factory.metrics.foot_skate``) is
  above ``max_foot_skate`` cm per frame. Real CMU walking is above 0.25 in 5% of its
  30-frame windows (right toe); blends of matched clips that lose a planted foot skate
  far more, and made the synthetic data's mean skating 1.6-2x real walking with a
  median below it. The anchor's node is exempt: people shuffle their feet as they sit
  down, and cutting it there cost approaches that keep clear of the seat.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from core.factory.metrics.foot_skate import FOOT_HEIGHT_THRESHOLD_M
from core.factory.body_proxies import capsule_points, sphere_points
from core.rotations import axis_angle_from_matrix
from core.skeleton import JOINT_INDEX, NUM_JOINTS

REASONS = ("floor", "floating", "collision", "unnatural", "unlikely", "stationary", "skating")
_KNEES = (JOINT_INDEX["left_knee"], JOINT_INDEX["right_knee"])
_NECK = JOINT_INDEX["neck"]
_TOES = (JOINT_INDEX["left_foot"], JOINT_INDEX["right_foot"])


@dataclass(frozen=True)
class PruneConfig:
    floor_tolerance: float = 0.05
    float_height: float = 0.12
    float_frames: int = 10
    landing_tolerance: float = 0.02
    sphere_tolerance: float = 0.0
    approach_tolerance: float = 0.02
    knee_limit: float = 0.25
    max_joint_speed: float = 12.0      # m/s
    max_cost: float = float("inf")
    min_travel: float = 0.1            # m of pelvis floor travel per 30-frame node
    max_foot_skate: float = 0.3          # cm per frame at 30 fps, either toe
    allowance_reach: float = 0.05      # m: a landing capsule point this close to the anchor's is forgiven its sink


def _max_run(mask: torch.Tensor) -> torch.Tensor:
    """(N, F) bool -> (N,) longest run of True."""
    run = torch.zeros(mask.shape[0], dtype=torch.int64)
    best = torch.zeros_like(run)
    for f in range(mask.shape[1]):
        run = torch.where(mask[:, f], run + 1, torch.zeros_like(run))
        best = torch.maximum(best, run)
    return best


def node_foot_skate(toes: torch.Tensor) -> torch.Tensor:
    """(N, F, T, 3) toe positions over a node (and the frame after it), 30 fps ->
    (N, T) foot skating in cm per frame, ``core.factory.metrics.foot_skate``'s definition."""
    step = (toes[:, 1:, :, :2] - toes[:, :-1, :, :2]).norm(dim=-1)
    height = 0.5 * (toes[:, 1:, :, 2] + toes[:, :-1, :, 2])
    weight = (2.0 - torch.pow(2.0, height / FOOT_HEIGHT_THRESHOLD_M)).clamp(0.0, 1.0)
    return 100.0 * (weight * step).mean(1)


def prune_check(rotations: torch.Tensor, joints: torch.Tensor, next_joints: torch.Tensor, cost: torch.Tensor,
                sdf, offsets, *, landing: bool, exclude_hands: bool, config: PruneConfig = PruneConfig(),
                landing_allowance: torch.Tensor | None = None,
                landing_points: torch.Tensor | None = None) -> torch.Tensor:
    """Args: rotations (N, F, 22, 3, 3), joints (N, F, 22, 3) of the node, next_joints
    (N, 22, 3) the frame that follows it, cost (N,), sdf: a callable (..., 3) -> (...),
    landing_allowance (C*S,) per capsule point (``capsule_points``' order), metres the
    anchor pose itself goes into the object (>= 0), forgiven in the landing node;
    landing_points (C*S, 3) where the anchor has those points (None: forgiven anywhere).
    Returns (N,) int64: -1 = keep, else the index of the reason in ``REASONS``."""
    n = joints.shape[0]
    reason = torch.full((n,), -1, dtype=torch.int64)

    def mark(mask, k):
        reason[(reason < 0) & mask] = k

    z = joints[..., 2]
    mark(z.min(-1).values.min(-1).values < -config.floor_tolerance, 0)
    sp, sr = sphere_points(joints)
    clearance = sdf(sp) - sr                                           # (N, F, P)
    supported = clearance.min(-1).values < 0.03
    lifted = (z.min(-1).values > config.float_height) & ~supported
    mark(_max_run(lifted) >= config.float_frames, 1)
    cp, cr = capsule_points(joints, offsets)
    if landing:
        pen = cr - sdf(cp)                                             # (N, F, C*S)
        if landing_allowance is not None:
            allow = landing_allowance.to(pen.dtype)
            if landing_points is not None:
                near = (cp - landing_points.to(cp.dtype)).norm(dim=-1) <= config.allowance_reach
                allow = torch.where(near, allow, torch.zeros_like(pen))
            pen = pen - allow
        if exclude_hands:
            from core.factory.anchors.fit import HAND_PARTS, _part_mask

            keep = torch.from_numpy(~_part_mask(offsets, HAND_PARTS))
            pen = pen[..., keep]
        mark(pen.amax((-1, -2)) > config.landing_tolerance, 2)
    else:
        mark(((-clearance).amax((-1, -2)) > config.sphere_tolerance)
             | ((cr - sdf(cp)).amax((-1, -2)) > config.approach_tolerance), 2)
    knee = axis_angle_from_matrix(rotations[:, :, list(_KNEES)])[..., 0]   # (N, F, 2)
    torso = joints[..., _NECK, :] - joints[..., 0, :]
    upside = torso[..., 2] / torso.norm(dim=-1).clamp_min(1e-6) < -0.2
    allj = torch.cat([joints, next_joints[:, None]], 1)
    speed = (allj[:, 1:] - allj[:, :-1]).norm(dim=-1).amax((-1, -2)) * 30.0
    mark((knee.amax((-1, -2)) > config.knee_limit) | upside.any(-1) | (speed > config.max_joint_speed), 3)
    mark(cost > config.max_cost, 4)
    if not landing:
        pelvis = torch.cat([joints[:, :, 0, :2], next_joints[:, None, 0, :2]], 1)
        travel = (pelvis[:, 1:] - pelvis[:, :-1]).norm(dim=-1).sum(-1)
        mark(travel < config.min_travel, 5)
    if not landing and config.max_foot_skate < float("inf"):
        mark(node_foot_skate(allj[:, :, list(_TOES)]).amax(-1) > config.max_foot_skate, 6)
    return reason
