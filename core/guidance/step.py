"""The guidance's step policy: when to guide, and how far each step goes.

Configured by ``GuidanceConfig`` (``core.guidance.config``); the sampler asks a
guidance's ``policy`` and knows nothing of the rules:

* the window: guide only at training steps k in [min_step, max_step], and not at all
  when alpha = 0;
* the step size: "polyak" scales the gradient by G / |grad G|^2 (Polyak's step for a
  target energy of 0: alpha = 2 is the full step to G = 0 along the gradient of a
  quadratic, whatever the motion's scale); "fixed" is the plain alpha * grad G;
* the field's gradient ("x0" mode, ``field_gradient``): exact (a field backward per
  iteration) or the field's offset held as the target for the step's iterations (one
  field forward per sampler step; the iterations back-propagate through the pose's
  forward kinematics only);
* backtracking ("x0" mode): per candidate, a step that does not lower G is refused
  and that candidate's step size halved (G is a steep quadratic in the root-velocity
  channels: a fixed step overshoots and can diverge).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from core.diffusion.on_entries import OnEntries
from core.guidance.config import GuidanceConfig


def step_scale(g: torch.Tensor, grad: torch.Tensor, config: GuidanceConfig) -> torch.Tensor:
    """(N,) what multiplies alpha: G / |grad G|^2 for the Polyak rule, else 1."""
    if config.step == "fixed":
        return torch.ones_like(g)
    return g / grad.flatten(1).pow(2).sum(dim=1).clamp_min(1e-12)


def descend_x0(x0: torch.Tensor, objective: Callable[[torch.Tensor], torch.Tensor], config: GuidanceConfig,
               local_model: Callable[[torch.Tensor], Callable[[torch.Tensor], torch.Tensor] | OnEntries] | None = None,
               ) -> torch.Tensor:
    """``config.iterations`` gradient steps of size alpha on G at the clean estimate.

    x0: (N, F, D) normalised; objective: (N, F, D) -> (N,). ``local_model(x0)``: a
    cheaper objective that models G near x0 (the guidance's ``local_objective``, or an
    ``OnEntries`` of it); with ``config.field_gradient == "offset"`` the iterations
    descend it instead of G (one field pass per call instead of one per iteration). With
    ``config.backtrack`` each candidate keeps a step only if it lowers its G, else it
    stays and its step size halves (monotone: G never goes up).
    """
    if config.field_gradient == "offset" and local_model is not None:
        objective = local_model(x0)
        if isinstance(objective, OnEntries):
            return objective.unpack(x0, _descend(objective.pack(x0), objective.objective, config))
    return _descend(x0, objective, config)


def _descend(x0: torch.Tensor, objective: Callable[[torch.Tensor], torch.Tensor], config: GuidanceConfig
             ) -> torch.Tensor:
    """The descent of ``descend_x0`` on x0 (N, ...) of any shape."""
    def value_and_grad(x: torch.Tensor, need_grad: bool) -> tuple[torch.Tensor, torch.Tensor | None]:
        if not need_grad:
            with torch.no_grad():
                return objective(x), None
        with torch.enable_grad():
            x_in = x.detach().requires_grad_(True)
            g = objective(x_in)
            (grad,) = torch.autograd.grad(g.sum(), x_in)
        return g.detach(), grad

    alpha = torch.full((x0.shape[0],), float(config.alpha), dtype=x0.dtype)
    per_row = (-1,) + (1,) * (x0.dim() - 1)   # (N,) -> broadcast over the rest
    g0, grad = value_and_grad(x0, True)
    for i in range(config.iterations):
        trial = x0 - (alpha * step_scale(g0, grad, config)).view(per_row) * grad
        last = i == config.iterations - 1
        if not config.backtrack:
            x0 = trial
            if not last:
                g0, grad = value_and_grad(x0, True)
            continue
        # the trial's value decides acceptance; its gradient is the next step's (one
        # field pass per iteration, none wasted on the last)
        g1, grad1 = value_and_grad(trial, not last)
        better = torch.isfinite(g1) & (g1 < g0)
        x0 = torch.where(better.view(per_row), trial, x0)
        alpha = torch.where(better, alpha, alpha * 0.5)
        if not last:
            g0 = torch.where(better, g1, g0)
            grad = torch.where(better.view(per_row), grad1, grad)
    return x0


class GuidanceStepPolicy:
    """What the sampler asks at every step (see the module docstring)."""

    def __init__(self, config: GuidanceConfig):
        self.config = config

    def active(self, t: int) -> bool:
        c = self.config
        return c.alpha > 0 and c.min_step <= t <= c.max_step

    @property
    def through_denoiser(self) -> bool:
        """True: the gradient is taken through the denoiser w.r.t. x_t (the paper)."""
        return self.config.gradient == "input"

    def descend(self, x0: torch.Tensor, objective: Callable[[torch.Tensor], torch.Tensor],
                local_model: Callable[[torch.Tensor], Callable[[torch.Tensor], torch.Tensor]] | None = None,
                ) -> torch.Tensor:
        """The "x0" mode: gradient steps on the clean estimate (no denoiser pass); on
        ``local_model(x0)`` where ``config.field_gradient`` is "offset"."""
        return descend_x0(x0, objective, self.config, local_model)

    def step_from_gradient(self, x0_hat: torch.Tensor, g: torch.Tensor, grad: torch.Tensor) -> torch.Tensor:
        """The "input" mode: one step of x0_hat along the gradient taken w.r.t. x_t."""
        return x0_hat - (self.config.alpha * step_scale(g, grad, self.config))[:, None, None] * grad
