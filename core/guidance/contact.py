"""Contact in the candidates' ranking: does the body in the last frame touch the object?

Best of N by the field's energy alone does not pick sitting candidates well: on 60
held-out seats, 10 candidates each, the lowest-energy candidate reached the seat (body
surface within 2 cm of it in the last frame) in 78% of the scenes, the first candidate
in 82%, while 98% of the scenes had a candidate that did. The candidates that miss
hover 2-7 cm (median 4 cm) above or beside the seat; the energy sums every pose point's
offset, and the candidates differ more in their arms, feet and heading than in those
last centimetres. The field learned the seat's height to about +-3.5 cm from 62 anchors
(``core.field.markers``), so it cannot be asked to make the distinction itself.

So the ranking adds what the sampler can measure exactly: the gap between the body
surface (the shipped template, fitted to the skeleton, skinned in the last frame of the
recovered motion -- what the user gets) and the object's surface points. A candidate
whose gap is over ``tolerance`` is penalised by ``weight * (gap - tolerance)^2``; among
candidates that touch, the field's energy decides. Ranking only: the penalty has no
gradient in the sampler (the whole body surface against 5000 object points at every
guidance step would cost more than the sampler does).

The whole surface, because the cheap stand-in does not do: the gap of the body-surface
markers (``core.field.markers``: pelvis, thighs and hands only) correlates with the
true gap by only 0.4 on those candidates -- seated bodies touch with the buttocks and
the backs of the thighs, skinned to several bones, which carry no marker.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.spatial
import torch

from core.body.skinning import skin
from core.body.template import DEFAULT_SHAPE, load_body_shape
from core.diffusion.conditions import Conditions, distinct_rows
from core.field.pose import to_object_frame
from core.guidance.scores import CandidateScores
from core.motion.recovery import last_pose_from_states
from core.skeleton import Skeleton


@dataclass(frozen=True)
class ContactConfig:
    """weight: the penalty per squared metre of gap beyond ``tolerance`` (0: off); with
    the default, a candidate 3 cm off the object scores 0.4 worse, against field energies
    of 0.01-0.1 between candidates that touch. tolerance: a gap this small counts as
    touching (metres; the object's surface points lie 1-2 cm apart)."""

    weight: float = 0.0
    tolerance: float = 0.01

    def __post_init__(self):
        if not (np.isfinite(self.weight) and self.weight >= 0):
            raise ValueError(f"the contact weight must be >= 0, got {self.weight}")
        if not (np.isfinite(self.tolerance) and self.tolerance >= 0):
            raise ValueError(f"the contact tolerance must be >= 0 m, got {self.tolerance}")


def last_frame_gaps(states: torch.Tensor, conditions: Conditions, fps: float = 30.0) -> np.ndarray:
    """(B, F, 336) pose states (not normalised) -> (B,) metres from the body surface in
    the last frame to the nearest of the object's points (0 where they touch exactly).

    The motion is recovered as the sampler's output is (``motion_from_pose_state`` with
    the skeleton: the root rotation reconciled), the body is the default template fitted
    to each candidate's skeleton (``conditions.offsets``). Candidates that share a
    skeleton are skinned in one batch, and share one point tree per distinct object;
    each gap is exact (``nearest_gaps``: all the candidates of one object together)."""
    with torch.no_grad():
        offsets = conditions.offsets.double()
        rot, root = last_pose_from_states(states, offsets, fps)
        gaps = np.empty(states.shape[0])
        trees: dict[int, scipy.spatial.cKDTree] = {}
        first_points, which_points = distinct_rows(conditions.object_points)
        first_body, which_body = distinct_rows(conditions.offsets)
        for g, i0 in enumerate(first_body.tolist()):
            members = torch.nonzero(which_body == g)[:, 0]
            body = load_body_shape(DEFAULT_SHAPE, Skeleton(offsets[i0].numpy().copy()))
            vertices, _ = skin(*body.tensors, rot[members], root[members])
            in_object = to_object_frame(vertices, conditions.object_pose[members].double()).numpy()
            keys = which_points[members].numpy()
            for key in np.unique(keys).tolist():
                if key not in trees:
                    trees[key] = scipy.spatial.cKDTree(conditions.object_points[int(first_points[key])].double().numpy())
                rows = np.flatnonzero(keys == key)
                gaps[members.numpy()[rows]] = nearest_gaps(trees[key], in_object[rows])
    return gaps


def nearest_gap(tree: scipy.spatial.cKDTree, points: np.ndarray, stride: int = 16) -> float:
    """min over ``points`` of the distance to the tree's nearest point, exactly: every
    ``stride``-th point first gives an upper bound b; a point outside the tree's bounding
    box grown by b is farther than b from every tree point, so only the points inside it
    are queried, and only within b (the tree prunes every branch farther away); the
    minimum is unchanged."""
    return float(nearest_gaps(tree, np.asarray(points)[None], stride)[0])


def nearest_gaps(tree: scipy.spatial.cKDTree, bodies: np.ndarray, stride: int = 16) -> np.ndarray:
    """(N, V, 3) point sets -> (N,) ``nearest_gap`` of each, the same numbers, in two
    queries for all of them instead of two each: the second is bounded by the largest of
    the bounds, and a point farther than its own set's bound b cannot lower that set's
    minimum below b."""
    n = len(bodies)
    bound = tree.query(bodies[:, ::stride].reshape(-1, 3), k=1)[0].reshape(n, -1).min(1)
    reach = np.nextafter(bound, np.inf)[:, None, None]
    inside = np.all((bodies >= tree.mins - reach) & (bodies <= tree.maxes + reach), axis=-1)   # (N, V)
    out = bound.copy()
    rows, cols = np.nonzero(inside)
    if len(rows):
        near = tree.query(bodies[rows, cols], k=1, distance_upper_bound=float(reach.max()))[0]
        np.minimum.at(out, rows, near)
    return out


def contact_penalty(gaps: np.ndarray, config: ContactConfig) -> np.ndarray:
    """(B,) gaps (m) -> (B,) ``weight * max(0, gap - tolerance)^2``."""
    return config.weight * np.maximum(np.asarray(gaps, dtype=np.float64) - config.tolerance, 0.0) ** 2


class ContactRanked:
    """A guidance whose descent is ``guidance``'s and whose ranking score adds the
    contact penalty (see the module docstring). ``config`` is the inner guidance's."""

    def __init__(self, guidance, contact: ContactConfig, fps: float = 30.0):
        self.guidance = guidance
        self.contact = contact
        self.fps = fps

    @property
    def config(self):
        return self.guidance.config

    @property
    def policy(self):
        return self.guidance.policy

    def prepare(self, conditions: Conditions):
        return self.guidance.prepare(conditions)

    def objective(self, states: torch.Tensor, conditions: Conditions, prepared) -> torch.Tensor:
        return self.guidance.objective(states, conditions, prepared)

    def local_objective(self, states: torch.Tensor, conditions: Conditions, prepared):
        return self.guidance.local_objective(states, conditions, prepared)

    def local_objective_on_entries(self, states: torch.Tensor, conditions: Conditions, prepared):
        on_entries = getattr(self.guidance, "local_objective_on_entries", None)
        return on_entries(states, conditions, prepared) if on_entries is not None else None

    def rank(self, states: torch.Tensor, conditions: Conditions, prepared) -> CandidateScores:
        field = self.guidance.score(states, conditions, prepared)
        if self.contact.weight == 0:
            return CandidateScores(field, field)
        penalty = contact_penalty(last_frame_gaps(states, conditions, self.fps), self.contact)
        return CandidateScores(field, field + torch.as_tensor(penalty, dtype=field.dtype))

    def score(self, states: torch.Tensor, conditions: Conditions, prepared) -> torch.Tensor:
        return self.rank(states, conditions, prepared).score
