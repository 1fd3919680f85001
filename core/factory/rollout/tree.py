"""Tree rollouts (the paper's Algorithm 1), batched across branches.

The object sits at the world origin in its canonical frame; the anchor pose is given in
that frame. From the anchor (the root), each node at depth d gets ``branches[d-1]``
children: each child is 30 frames proposed by the time-reversed model before its
parent's first frame. A proposal that PruneCheck rejects is retried, up to
``max_tries`` times per child. Every root-to-leaf path, played forwards, is
``depth * 30`` frames that end in the anchor pose itself (the anchor frame is appended
untouched, the earliest proposed frame dropped, so a path is 150 frames at depth 5).
Paths whose first pelvis position is within ``min_start_distance`` of the object
(floor distance to the object's canonical origin) are dropped.

The trajectory goal of a child at depth 1 is a random floor point ``start_radius`` from
the object in a random direction (all directions); deeper children jitter their
parent's goal by ``goal_jitter`` radians. A goal behind the object (more than
``detour_bearing`` from its front, +Y) is not steered at directly by the first
``detour_depths`` nodes: the straight way there from a seated anchor runs through the
seat's back, so nearly every such branch was cut as a collision and approaches from
behind were rare (74 of 36,673 sit motions). Those nodes steer at a waypoint beside the
object instead (``detour_radius`` out, at ``detour_side`` from the front, on the goal's
side), and the deeper nodes at the goal: played forwards, the person walks round the
object and turns into the seat. Off by default (``detour_depths`` 0); sit datasets turn it
on (``core.factory.rollout.dataset.rollout_config``): lift objects have no back, and lift
approaches already come evenly from every side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from core.factory.prior.base import NODE_FRAMES, PoseHistory, ReverseMotionModel, TrajectoryGoal
from core.factory.body_proxies import capsule_points
from core.factory.rollout.prune import REASONS, PruneConfig, prune_check
from core.skeleton import forward_kinematics


@dataclass(frozen=True)
class RolloutConfig:
    branches: tuple[int, ...] = (6, 6, 2, 2, 2)
    max_tries: int = 20
    min_start_distance: float = 1.0
    start_radius: tuple[float, float] = (3.0, 6.0)
    goal_jitter: float = 0.35
    landing_goal_weight: float = 0.3   # the first node: the pose matters more than the path
    detour_bearing: float = 100.0      # degrees from the object's front beyond which a goal is "behind"
    detour_depths: int = 0             # nodes from the anchor that steer at the waypoint instead (0: none)
    detour_side: float = 90.0          # the waypoint's bearing from the front, degrees (on the goal's side)
    detour_radius: float = 1.5         # the waypoint's floor distance from the object, m
    prune: PruneConfig = field(default_factory=PruneConfig)

    @property
    def frames(self) -> int:
        return NODE_FRAMES * len(self.branches)


@dataclass
class TreeResult:
    """rotations (P, F, 22, 3, 3), root (P, F, 3), joints (P, F, 22, 3) of the kept
    paths (object frame, forwards in time, last frame = the anchor); pruned: counts per
    reason (plus ``exhausted``: children never found in ``max_tries``, and
    ``near_start``: paths dropped for starting too close); leaves: paths before the
    start-distance filter; nodes: accepted nodes per depth."""

    rotations: torch.Tensor
    root: torch.Tensor
    joints: torch.Tensor
    pruned: dict
    leaves: int
    nodes: list


def steering_point(goal: torch.Tensor, depth: int, config: RolloutConfig) -> torch.Tensor:
    """(B, 2) goals (object frame, front +Y) -> (B, 2) the floor points the nodes at
    ``depth`` steer at: the goal itself, or for a goal behind the object in the first
    ``detour_depths`` nodes, the waypoint beside the object on the goal's side."""
    if depth > config.detour_depths:
        return goal
    bearing = torch.atan2(goal[:, 0], goal[:, 1])              # 0 = the front, +-pi = behind
    behind = bearing.abs() > math.radians(config.detour_bearing)
    side = torch.where(bearing >= 0, 1.0, -1.0) * math.radians(config.detour_side)
    waypoint = torch.stack([torch.sin(side), torch.cos(side)], -1) * config.detour_radius
    return torch.where(behind[:, None], waypoint.to(goal.dtype), goal)


def grow_tree(anchor_rotations: torch.Tensor, anchor_root: torch.Tensor, offsets, model: ReverseMotionModel,
              sdf, generator: torch.Generator, config: RolloutConfig = RolloutConfig(), *,
              exclude_hands: bool = False) -> TreeResult:
    """anchor_rotations (22, 3, 3), anchor_root (3,) in the object frame; ``sdf`` the
    object's signed distance (callable on (..., 3) torch points)."""
    offsets_t = torch.tensor(np.array(offsets, dtype=np.float32))
    offsets_np = offsets_t.double().numpy()
    a_rot = anchor_rotations.float()[None, None]
    a_root = anchor_root.float()[None, None]
    a_joints, _ = forward_kinematics(a_rot, a_root, offsets_t)
    # what the anchor pose itself sinks into its object (capsules are fatter than the
    # body surface the object was fitted to): the landing node is forgiven that much
    cp, cr = capsule_points(a_joints[0, 0], offsets_np)
    allowance = (cr - sdf(cp)).clamp_min(0.0)
    # depth-0 "node": the anchor frame
    levels = [dict(rot=a_rot, root=a_root, joints=a_joints, parent=torch.zeros(1, dtype=torch.int64),
                   goal=torch.zeros(1, 2))]
    pruned = {r: 0 for r in REASONS}
    pruned["exhausted"] = 0
    for depth, count in enumerate(config.branches, start=1):
        parent = levels[-1]
        n_parent = parent["rot"].shape[0]
        if n_parent == 0:
            break
        need = torch.full((n_parent,), count, dtype=torch.int64)
        accepted = {k: [] for k in ("rot", "root", "joints", "parent", "goal")}
        seen = [set() for _ in range(n_parent)]
        for _ in range(config.max_tries):
            if int(need.sum()) == 0:
                break
            rows = torch.repeat_interleave(torch.arange(n_parent), need)
            b = rows.numel()
            if depth == 1:
                theta = torch.rand(b, generator=generator) * (2 * math.pi)
                lo, hi = config.start_radius
                radius = lo + (hi - lo) * torch.rand(b, generator=generator)
                goal = torch.stack([torch.cos(theta), torch.sin(theta)], -1) * radius[:, None]
            else:
                g = parent["goal"][rows]
                jitter = (torch.rand(b, generator=generator) * 2 - 1) * config.goal_jitter
                c, s = torch.cos(jitter), torch.sin(jitter)
                goal = torch.stack([c * g[:, 0] - s * g[:, 1], s * g[:, 0] + c * g[:, 1]], -1)
            history = PoseHistory(parent["rot"][rows, :2], parent["root"][rows, :2], offsets_t)
            prop = model.propose_previous(history, TrajectoryGoal(steering_point(goal, depth, config), torch.zeros(2), config.landing_goal_weight if depth == 1 else 1.0), generator, 1)
            joints, _ = forward_kinematics(prop.rotations, prop.root, offsets_t)
            reason = prune_check(prop.rotations, joints, parent["joints"][rows, 0], prop.cost, sdf, offsets_np,
                                 landing=depth == 1, exclude_hands=exclude_hands, config=config.prune,
                                 landing_allowance=allowance, landing_points=cp)
            for k, name in enumerate(REASONS):
                pruned[name] += int((reason == k).sum())
            keep = []
            for i in torch.nonzero(reason < 0).squeeze(1).tolist():
                p = int(rows[i])
                if need[p] == 0:
                    continue
                if prop.key is not None:
                    key = int(prop.key[i])
                    if key in seen[p]:
                        continue
                    seen[p].add(key)
                need[p] -= 1
                keep.append(i)
            if keep:
                idx = torch.tensor(keep)
                accepted["rot"].append(prop.rotations[idx])
                accepted["root"].append(prop.root[idx])
                accepted["joints"].append(joints[idx])
                accepted["parent"].append(rows[idx])
                accepted["goal"].append(goal[idx])
        pruned["exhausted"] += int(need.sum())
        if not accepted["rot"]:
            levels.append(dict(rot=torch.zeros(0, NODE_FRAMES, 22, 3, 3), root=torch.zeros(0, NODE_FRAMES, 3),
                               joints=torch.zeros(0, NODE_FRAMES, 22, 3), parent=torch.zeros(0, dtype=torch.int64),
                               goal=torch.zeros(0, 2)))
            break
        level = {k: torch.cat(v) for k, v in accepted.items()}
        order = torch.argsort(level["parent"], stable=True)     # children grouped by parent
        levels.append({k: v[order] for k, v in level.items()})
    nodes = [lv["rot"].shape[0] for lv in levels[1:]]
    if len(levels) - 1 < len(config.branches) or levels[-1]["rot"].shape[0] == 0:
        empty = torch.zeros(0, config.frames)
        return TreeResult(empty.new_zeros(0, config.frames, 22, 3, 3), empty.new_zeros(0, config.frames, 3),
                          empty.new_zeros(0, config.frames, 22, 3), pruned, 0, nodes)
    # walk each leaf up to the root
    leaf = levels[-1]
    n_leaf = leaf["rot"].shape[0]
    pieces = {k: [] for k in ("rot", "root", "joints")}
    index = torch.arange(n_leaf)
    for d in range(len(levels) - 1, 0, -1):
        lv = levels[d]
        for k in pieces:
            pieces[k].append(lv[k][index])
        index = lv["parent"][index]
    for k in pieces:
        pieces[k].append(levels[0][k].expand((n_leaf,) + levels[0][k].shape[1:]))
    rot = torch.cat(pieces["rot"], 1)[:, 1:]
    root = torch.cat(pieces["root"], 1)[:, 1:]
    joints = torch.cat(pieces["joints"], 1)[:, 1:]
    start = root[:, 0, :2].norm(dim=-1)
    ok = start >= config.min_start_distance
    pruned["near_start"] = int((~ok).sum())
    return TreeResult(rot[ok], root[ok], joints[ok], pruned, n_leaf, nodes)
