"""The guidance's frozen config (strength, gradient mode, step window, step rule)."""

from __future__ import annotations

from dataclasses import dataclass

GRADIENT_MODES = ("x0", "input")
STEP_RULES = ("polyak", "fixed")
FIELD_GRADIENTS = ("exact", "offset")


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
    a quadratic, whatever the motion's scale; "fixed" is the plain alpha * grad G.
    field_gradient ("x0" mode): "exact" back-propagates through the field at every
    iteration (one field forward and backward each); "offset" evaluates the field once
    per sampler step and descends ||P(x0) - (P0 + F(P0))||^2, the field's own offset
    held as the target pose (its gradient goes through the pose's forward kinematics
    only: the offset field is trained so that P + F(P) is a valid pose, so near P0
    dF/dP ~ -I and this is the exact gradient's first-order model; see
    ``FieldGuidance.local_objective``)."""

    alpha: float = 1.0
    gradient: str = "x0"
    min_step: int = 0
    max_step: int = 1000
    iterations: int = 1   # gradient steps per sampler step ("x0" only: each is one field pass, no denoiser)
    backtrack: bool = True  # "x0": keep a step only where it lowers G, else halve that candidate's step
    step: str = "polyak"    # "polyak": alpha * G / |grad G|^2 (scale-free); "fixed": alpha
    field_gradient: str = "exact"  # "x0" mode: "exact" (field backward per iteration) or "offset" (one field pass per step)

    def __post_init__(self):
        if self.gradient not in GRADIENT_MODES:
            raise ValueError(f"gradient must be one of {GRADIENT_MODES}, got {self.gradient!r}")
        if not self.alpha >= 0:
            raise ValueError(f"guidance strength must be >= 0, got {self.alpha}")
        if self.step not in STEP_RULES:
            raise ValueError(f"step must be one of {STEP_RULES}, got {self.step!r}")
        if self.field_gradient not in FIELD_GRADIENTS:
            raise ValueError(f"field_gradient must be one of {FIELD_GRADIENTS}, got {self.field_gradient!r}")
        if self.iterations < 1:
            raise ValueError(f"guidance iterations must be >= 1, got {self.iterations}")
