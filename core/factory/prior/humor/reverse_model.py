"""``HumorReverseModel``: the CVAE behind the ``ReverseMotionModel`` interface.

From each branch's earliest pose (history frame 0; frame 1, one real frame later, gives
the velocities, else the pose is taken as still) the prior is rolled out 30 steps back
in time (``rollout.sample_rollout``, z ~ p(z | x_t) drawn with the caller's generator),
on the branch's skeleton, in the history's world frame, and flipped into time order
(the last proposed frame is the one just before history frame 0).

Cost: the mean over the 30 steps of -log p(z_s | x_s) of the drawn latents (nats per
step; lower = a more typical draw under the learned prior).

Goal: with a ``TrajectoryGoal``, ``candidates`` rollouts are drawn per wanted proposal
and the ``count`` with the lowest cost + goal.weight * ``goal_cost_per_m`` * (distance
of the earliest proposed pelvis to goal.start_point minus that distance now) are kept:
pasts that come from the start point win. The returned cost stays the prior term alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from core.factory.prior.base import NODE_FRAMES, PoseHistory, Proposal, TrajectoryGoal
from core.factory.prior.humor.model import HumorVAE
from core.factory.prior.humor.rollout import sample_rollout


@dataclass(frozen=True)
class HumorSamplingConfig:
    candidates: int = 4            # rollouts drawn per kept proposal when a goal is given
    goal_cost_per_m: float = 20.0  # nats per metre of progress away from the start point


class HumorReverseModel:
    name = "humor"

    def __init__(self, model: HumorVAE, config: HumorSamplingConfig = HumorSamplingConfig()):
        self.model = model.eval()
        self.config = config

    def propose_previous(self, history: PoseHistory, goal: TrajectoryGoal | None,
                         generator: torch.Generator, count: int) -> Proposal:
        b = history.batch
        per = count * (self.config.candidates if goal is not None else 1)
        rot = history.rotations.float()
        root = history.root.float()
        later = 1 if rot.shape[1] > 1 else 0
        rep = lambda t: t.repeat_interleave(per, 0)  # noqa: E731
        offsets = history.offsets.float().expand(b * per, -1, -1)
        r, t, log_prior, _ = sample_rollout(self.model, rep(rot[:, later]), rep(root[:, later]),
                                            rep(rot[:, 0]), rep(root[:, 0]), offsets, NODE_FRAMES, generator)
        cost = -log_prior / NODE_FRAMES
        if goal is not None and per > count:
            start = goal.start_point.float().repeat_interleave(per, 0)
            progress = (t[:, -1, :2] - start).norm(dim=-1) - (rep(root[:, 0])[:, :2] - start).norm(dim=-1)
            score = (cost + goal.weight * self.config.goal_cost_per_m * progress).reshape(b, per)
            # stable choice: ties keep the earlier draw
            pick = torch.sort(score, dim=1, stable=True).indices[:, :count]
            rows = (pick + torch.arange(b)[:, None] * per).reshape(-1)
            r, t, cost = r[rows], t[rows], cost[rows]
        return Proposal(r.flip(1).contiguous(), t.flip(1).contiguous(), cost)
