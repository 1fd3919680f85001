"""Guidance objectives for the sampler: an object with its own config (diffusers style).

A guidance computes, for a batch of predicted clean motions, one objective value G per
candidate (lower is better). The sampler applies it at every step as

    x0_tilde = x0_hat - alpha * grad G(x0_hat)

where the gradient is taken either directly with respect to x0_hat (``"x0"``, cheap:
no back-propagation through the denoiser) or through the denoiser with respect to the
noisy input x_t (``"input"``, the paper). The final score ranks the candidates (best of
N): G itself, plus, where the weights ask for it, a contact penalty (``contact.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import torch

from core.diffusion.conditions import Conditions, distinct_rows
from core.field.pose import LastPoseEntries, last_pose, simplified_pose_window, to_object_frame, window_to_object_frame
from core.motion.pose_state import LAYOUT
from core.guidance.config import GRADIENT_MODES, STEP_RULES, GuidanceConfig
from core.guidance.contact import ContactConfig, ContactRanked
from core.guidance.scores import CandidateScores
from core.guidance.step import GuidanceStepPolicy

@dataclass(frozen=True)
class LocalOnEntries:
    """A local objective on packed state entries: ``objective`` maps (B, K) entries
    (``entries.pack`` of the pose states, not normalised) to (B,) G'."""

    entries: LastPoseEntries
    objective: Callable[[torch.Tensor], torch.Tensor]


class Guidance(Protocol):
    config: GuidanceConfig
    policy: GuidanceStepPolicy   # when to guide and how far (``step.py``)

    def prepare(self, conditions: Conditions) -> object:
        """Precompute what does not change over the loop (e.g. object tokens)."""

    def objective(self, states: torch.Tensor, conditions: Conditions, prepared: object) -> torch.Tensor:
        """(B, F, 336) pose states (not normalised) -> (B,) G, differentiable."""

    def rank(self, states: torch.Tensor, conditions: Conditions, prepared: object) -> CandidateScores:
        """(B, F, 336) final pose states -> the energy G and the score that ranks the
        candidates (G plus any ranking penalty; no gradient)."""

    def local_objective(self, states: torch.Tensor, conditions: Conditions, prepared: object):
        """A cheaper objective that models G near ``states`` (one field pass now, none
        when it is called): (B, F, 336) -> (B,), differentiable; equal to G at ``states``."""


class FieldGuidance:
    """G = ||F(last pose)||^2 for an interaction field F (``core.field.model``)."""

    def __init__(self, field, config: GuidanceConfig = GuidanceConfig(), fps: float = 30.0):
        self.field = field
        self.config = config
        self.fps = fps

    @property
    def policy(self) -> GuidanceStepPolicy:
        return GuidanceStepPolicy(self.config)

    def prepare(self, conditions: Conditions) -> torch.Tensor:
        """The object's token, computed once per distinct object of the batch."""
        first, which = distinct_rows(conditions.object_points)
        with torch.no_grad():
            return self.field.encode_object(conditions.object_points[first])[which]

    def pose(self, states: torch.Tensor, conditions: Conditions) -> torch.Tensor:
        """(B, F, 336) -> (B, 23 + markers, 3) the field's input: the simplified last pose
        in the object's frame; for a multi-frame field (``FieldConfig.frames`` = T > 1) the
        window of the last T poses, (B, T, 23 + markers, 3)."""
        config = getattr(self.field, "config", None)
        markers, frames = getattr(config, "markers", 0), getattr(config, "frames", 1)
        window = simplified_pose_window(states, conditions.offsets.to(states.dtype), self.fps, markers, frames)
        window = window_to_object_frame(window, conditions.object_pose.to(states.dtype))
        return window if frames > 1 else window[:, 0]

    def objective(self, states: torch.Tensor, conditions: Conditions, prepared: torch.Tensor) -> torch.Tensor:
        return self.field.energy(self.pose(states, conditions), conditions.object_points, object_token=prepared)

    def _held_target(self, states: torch.Tensor, conditions: Conditions, prepared: torch.Tensor) -> torch.Tensor:
        """(B, 23, 3) the last pose plus the offset the field predicts for it, P0 + F(P0)
        (the local objectives' target), in the object's frame; no gradient."""
        with torch.no_grad():
            pose0 = self.pose(states, conditions)
            return last_pose(pose0) + self.field.predict(pose0, conditions.object_points, object_token=prepared)

    def local_objective(self, states: torch.Tensor, conditions: Conditions, prepared: torch.Tensor):
        """G's first-order model near ``states``: the offset the field predicts there,
        dX = F(P0), held as the target, G'(x) = ||P(x) - (P0 + dX)||^2 (= G at P0). The
        offset field is trained so that P + F(P) is a valid pose: near P0 dF/dP ~ -I, and
        grad G = 2 (dF/dP)^T F ~ -2 F(P0) = grad G' there. Descending G' costs the pose's
        forward kinematics only, no field backward. A single-distance field has no
        offset: its exact G is returned."""
        if getattr(getattr(self.field, "config", None), "kind", "offset") != "offset":
            return lambda s: self.objective(s, conditions, prepared)
        target = self._held_target(states, conditions, prepared)

        def surrogate(s: torch.Tensor) -> torch.Tensor:
            return (last_pose(self.pose(s, conditions)) - target.to(s.dtype)).pow(2).flatten(1).sum(-1)

        return surrogate

    def local_objective_on_entries(self, states: torch.Tensor, conditions: Conditions,
                                   prepared: torch.Tensor) -> LocalOnEntries | None:
        """``local_objective`` as a function of the entries the last pose reads
        (``LastPoseEntries``): the same G', its gradient on F x 336 numbers computed on
        336 + 2 (F - 1) of them (measured: the descent's full-size copies, slices and their
        backward were most of its time). None where that does not apply (a single-distance
        field, markers or a multi-frame window)."""
        config = getattr(self.field, "config", None)
        if (getattr(config, "kind", "offset") != "offset" or getattr(config, "markers", 0)
                or getattr(config, "frames", 1) != 1):
            return None
        entries = LastPoseEntries(states.shape[1], states.shape[2])
        target = self._held_target(states, conditions, prepared)
        start_xy = states[:, 0, LAYOUT.root][:, :2].detach()
        offsets = conditions.offsets.to(states.dtype)
        object_pose = conditions.object_pose.to(states.dtype)

        def surrogate(packed: torch.Tensor) -> torch.Tensor:
            pose = to_object_frame(entries.last_pose(packed, start_xy.to(packed.dtype), offsets.to(packed.dtype),
                                                     self.fps), object_pose.to(packed.dtype))
            return (pose - target.to(packed.dtype)).pow(2).flatten(1).sum(-1)

        return LocalOnEntries(entries, surrogate)

    def score(self, states: torch.Tensor, conditions: Conditions, prepared: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self.objective(states, conditions, prepared)

    def rank(self, states: torch.Tensor, conditions: Conditions, prepared: torch.Tensor) -> CandidateScores:
        energy = self.score(states, conditions, prepared)
        return CandidateScores(energy, energy)


class SumGuidance:
    """G = sum_i w_i G_i over several guidances (e.g. the learned field plus the
    nearest-anchor field): one objective to descend and to rank the candidates by.
    The step rule and strength are this object's ``config``; the parts' configs are
    not used."""

    def __init__(self, parts, weights=None, config: GuidanceConfig = GuidanceConfig()):
        self.parts = tuple(parts)
        self.weights = tuple(1.0 for _ in self.parts) if weights is None else tuple(float(w) for w in weights)
        if len(self.weights) != len(self.parts) or not self.parts:
            raise ValueError("SumGuidance needs one weight per part and at least one part")
        self.config = config

    @property
    def policy(self) -> GuidanceStepPolicy:
        return GuidanceStepPolicy(self.config)

    def prepare(self, conditions: Conditions) -> tuple:
        return tuple(p.prepare(conditions) for p in self.parts)

    def objective(self, states: torch.Tensor, conditions: Conditions, prepared: tuple) -> torch.Tensor:
        return sum(w * p.objective(states, conditions, prep)
                   for w, p, prep in zip(self.weights, self.parts, prepared))

    def local_objective(self, states: torch.Tensor, conditions: Conditions, prepared: tuple):
        parts = [(w, p.local_objective(states, conditions, prep))
                 for w, p, prep in zip(self.weights, self.parts, prepared)]
        return lambda s: sum(w * f(s) for w, f in parts)

    def score(self, states: torch.Tensor, conditions: Conditions, prepared: tuple) -> torch.Tensor:
        return sum(w * p.score(states, conditions, prep)
                   for w, p, prep in zip(self.weights, self.parts, prepared))

    def rank(self, states: torch.Tensor, conditions: Conditions, prepared: tuple) -> CandidateScores:
        energy = self.score(states, conditions, prepared)
        return CandidateScores(energy, energy)


def interaction_guidance(field, config: GuidanceConfig, anchor_field=None, anchor_weight: float = 0.0,
                         fps: float = 30.0, contact: ContactConfig = ContactConfig()):
    """The guidance a weights folder asks for: its learned field's energy, plus
    ``anchor_weight`` times the nearest-anchor field's when that weight is > 0 (an
    experiment, off in the shipped defaults: on seats it has not seen, the learned
    field's zero sits a few cm off the seat and its energy alone ranks the candidates
    no better than the first one; the distance to the nearest real anchor pose was
    meant to correct that -- on 100 held-out sit scenes it did not, see the model card);
    ranked with the contact penalty where ``contact.weight`` > 0 (``contact.py``)."""
    if anchor_weight < 0:
        raise ValueError(f"the anchor weight must be >= 0, got {anchor_weight}")
    guidance = FieldGuidance(field, config, fps)
    if anchor_weight > 0:
        if anchor_field is None:
            raise ValueError("an anchor weight > 0 needs the nearest-anchor field")
        guidance = SumGuidance([guidance, FieldGuidance(anchor_field, config, fps)], [1.0, anchor_weight], config)
    return ContactRanked(guidance, contact, fps) if contact.weight > 0 else guidance
