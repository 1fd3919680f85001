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

from dataclasses import dataclass
from typing import Protocol

import torch

from core.diffusion.conditions import Conditions
from core.field.pose import simplified_last_pose, to_object_frame
from core.guidance.contact import ContactConfig, ContactRanked

GRADIENT_MODES = ("x0", "input")
STEP_RULES = ("polyak", "fixed")


@dataclass(frozen=True)
class GuidanceConfig:
    """alpha: the step size on normalised x0; gradient: "x0" (cheap) or "input" (paper);
    min_step / max_step: guide only at training steps k in [min_step, max_step];
    iterations: gradient steps on x0 per sampler step (the "x0" mode; the "input" mode
    takes the paper's one step through the denoiser); backtrack: per candidate, a step
    that does not lower G is refused and that candidate's step size halved (G is a
    steep quadratic in the root-velocity channels: a fixed step overshoots and can
    diverge); step: "polyak" scales the gradient by G / |grad G|^2 (Polyak's step for
    a target energy of 0), so alpha = 2 is the full step to G = 0 along the gradient of
    a quadratic, whatever the motion's scale; "fixed" is the plain alpha * grad G."""

    alpha: float = 1.0
    gradient: str = "x0"
    min_step: int = 0
    max_step: int = 1000
    iterations: int = 1   # gradient steps per sampler step ("x0" only: each is one field pass, no denoiser)
    backtrack: bool = True  # "x0": keep a step only where it lowers G, else halve that candidate's step
    step: str = "polyak"    # "polyak": alpha * G / |grad G|^2 (scale-free); "fixed": alpha

    def __post_init__(self):
        if self.gradient not in GRADIENT_MODES:
            raise ValueError(f"gradient must be one of {GRADIENT_MODES}, got {self.gradient!r}")
        if not self.alpha >= 0:
            raise ValueError(f"guidance strength must be >= 0, got {self.alpha}")
        if self.step not in STEP_RULES:
            raise ValueError(f"step must be one of {STEP_RULES}, got {self.step!r}")
        if self.iterations < 1:
            raise ValueError(f"guidance iterations must be >= 1, got {self.iterations}")


class Guidance(Protocol):
    config: GuidanceConfig

    def prepare(self, conditions: Conditions) -> object:
        """Precompute what does not change over the loop (e.g. object tokens)."""

    def objective(self, states: torch.Tensor, conditions: Conditions, prepared: object) -> torch.Tensor:
        """(B, F, 336) pose states (not normalised) -> (B,) G, differentiable."""

    def score(self, states: torch.Tensor, conditions: Conditions, prepared: object) -> torch.Tensor:
        """(B, F, 336) final pose states -> (B,) what ranks the candidates (no gradient)."""


class FieldGuidance:
    """G = ||F(last pose)||^2 for an interaction field F (``core.field.model``)."""

    def __init__(self, field, config: GuidanceConfig = GuidanceConfig(), fps: float = 30.0):
        self.field = field
        self.config = config
        self.fps = fps

    def prepare(self, conditions: Conditions) -> torch.Tensor:
        with torch.no_grad():
            return self.field.encode_object(conditions.object_points)

    def objective(self, states: torch.Tensor, conditions: Conditions, prepared: torch.Tensor) -> torch.Tensor:
        markers = getattr(getattr(self.field, "config", None), "markers", 0)
        pose = simplified_last_pose(states, conditions.offsets.to(states.dtype), self.fps, markers)
        pose = to_object_frame(pose, conditions.object_pose.to(states.dtype))
        return self.field.energy(pose, conditions.object_points, object_token=prepared)

    def score(self, states: torch.Tensor, conditions: Conditions, prepared: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self.objective(states, conditions, prepared)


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

    def prepare(self, conditions: Conditions) -> tuple:
        return tuple(p.prepare(conditions) for p in self.parts)

    def objective(self, states: torch.Tensor, conditions: Conditions, prepared: tuple) -> torch.Tensor:
        return sum(w * p.objective(states, conditions, prep)
                   for w, p, prep in zip(self.weights, self.parts, prepared))

    def score(self, states: torch.Tensor, conditions: Conditions, prepared: tuple) -> torch.Tensor:
        return sum(w * p.score(states, conditions, prep)
                   for w, p, prep in zip(self.weights, self.parts, prepared))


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
