"""The interface every time-reversed motion model implements.

A rollout holds, per branch, the motion so far: its *earliest* frames come first (the
model extends the motion into the past). Everything is in one world frame (the rollout
puts the object's canonical frame there: Z up, floor at z = 0).

    history.rotations  (B, T, 22, 3, 3) float32 local joint rotations, T >= 1
    history.root       (B, T, 3)        float32 pelvis positions
    history.offsets    (22, 3)          the skeleton all branches share (the anchor's)

``propose_previous(history, goal, generator, count)`` returns ``count`` proposals per
branch, grouped by branch (row b * count + i is proposal i of branch b), each the 30
frames that come just before ``history``'s first frame, in time order (the last
proposed frame is followed by history frame 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import torch

NODE_FRAMES = 30


@dataclass(frozen=True)
class PoseHistory:
    rotations: torch.Tensor   # (B, T, 22, 3, 3)
    root: torch.Tensor        # (B, T, 3)
    offsets: torch.Tensor     # (22, 3)

    @property
    def batch(self) -> int:
        return self.rotations.shape[0]


@dataclass(frozen=True)
class TrajectoryGoal:
    """What the past should look like (the trajectory term of motion matching, in
    reverse): per branch, a floor point (B, 2) the person should have come from, and an
    object centre (2,) they should be moving away from, going back in time."""

    start_point: torch.Tensor   # (B, 2)
    object_xy: torch.Tensor     # (2,)
    weight: float = 1.0         # how hard the past is pulled towards the start point


@dataclass(frozen=True)
class Proposal:
    rotations: torch.Tensor   # (B * count, 30, 22, 3, 3)
    root: torch.Tensor        # (B * count, 30, 3)
    cost: torch.Tensor        # (B * count,) the model's own mismatch (lower = more likely)
    key: torch.Tensor | None = None   # (B * count,) int64 identity of a proposal (equal keys: duplicates)


class ReverseMotionModel(Protocol):
    name: str

    def propose_previous(self, history: PoseHistory, goal: TrajectoryGoal | None,
                         generator: torch.Generator, count: int) -> Proposal:
        ...
