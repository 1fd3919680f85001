"""The one sampler loop: plan (ancestral or DDIM), classifier-free guidance, guidance
objective, best of N, cancel, NaN check.

``sample_guided_steps`` is the loop, written once, as a generator: it yields a
``SamplerStep`` after every denoising update and returns the ``SampleResult``. A
Blender modal operator can advance it a few steps per timer tick; ``sample_guided``
runs it to the end and calls ``progress(done, total)`` after every step (return False
to cancel -> ``CancelledError``).

Per step, with x_t the current noisy motions (normalised):

    x0_hat   = M(x_t, t) + s (M(x_t, t, C) - M(x_t, t))        classifier-free guidance
               (its first pose replaced by the start pose: inpainting the known frame)
    x0_tilde = x0_hat - alpha * grad G(x0_hat)                  guidance (optional)
    x_s      = plan.step(x0_tilde, x_t, t, s, noise)            ancestral / DDIM

The gradient is taken on x0_hat ("x0") or, as in the paper, through the denoiser with
respect to x_t ("input"). The candidates are ranked by the guidance's score of their final
motion (G, plus a contact penalty where the guidance adds one: ``core.guidance``).
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass

import torch

from core.diffusion.conditions import Conditions
from core.diffusion.denoiser import Denoiser
from core.diffusion.schedule import SamplingPlan
from core.errors import CancelledError, NiftyError


class SamplerError(NiftyError):
    """The sampler produced NaN or inf (bad weights, or a guidance strength far too high)."""


@dataclass(frozen=True)
class SamplerStep:
    index: int        # updates done, 1 .. total
    total: int
    timestep: int     # the training step just denoised


@dataclass(frozen=True)
class SampleResult:
    """states: (N, F, 336) pose states (not normalised); scores: (N,) the guidance's
    final score (G, plus any contact penalty; zeros without guidance); best: index of the
    lowest score."""

    states: torch.Tensor
    scores: torch.Tensor
    best: int


def _check_finite(x: torch.Tensor, what: str, step: int) -> None:
    if not torch.isfinite(x).all():
        raise SamplerError(
            f"the sampler produced NaN or inf in {what} at diffusion step {step}; "
            "lower the guidance strength, or check the weights file"
        )


def step_scale(g: torch.Tensor, grad: torch.Tensor, config) -> torch.Tensor:
    """(N,) what multiplies alpha: G / |grad G|^2 for the Polyak rule, else 1."""
    if config.step == "fixed":
        return torch.ones_like(g)
    return g / grad.flatten(1).pow(2).sum(dim=1).clamp_min(1e-12)


def descend_x0(x0: torch.Tensor, objective: Callable[[torch.Tensor], torch.Tensor], config) -> torch.Tensor:
    """``config.iterations`` gradient steps of size alpha on G at the clean estimate.

    x0: (N, F, D) normalised; objective: (N, F, D) -> (N,). With ``config.backtrack``
    each candidate keeps a step only if it lowers its G, else it stays and its step size
    halves (monotone: G never goes up).
    """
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
    g0, grad = value_and_grad(x0, True)
    for i in range(config.iterations):
        trial = x0 - (alpha * step_scale(g0, grad, config))[:, None, None] * grad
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
        x0 = torch.where(better[:, None, None], trial, x0)
        alpha = torch.where(better, alpha, alpha * 0.5)
        if not last:
            g0 = torch.where(better, g1, g0)
            grad = torch.where(better[:, None, None], grad1, grad)
    return x0


def sample_guided_steps(
    model: Denoiser,
    conditions: Conditions,
    plan: SamplingPlan,
    guidance=None,
    cfg_scale: float = 1.0,
    num_samples: int = 10,
    generator: torch.Generator | None = None,
) -> Generator[SamplerStep, None, SampleResult]:
    """The sampler loop (see the module docstring).

    conditions: batch 1 (shared by every candidate) or ``num_samples`` (one per
    candidate, e.g. the four object orientations). ``generator`` seeds the initial
    noise and every stochastic update: the same seed gives the same bytes.
    """
    if generator is None:
        generator = torch.Generator().manual_seed(0)
    cfg = model.config
    cond = conditions.expand(num_samples).to(torch.float32)
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            encoded = model.encode_conditions(cond)
        prepared = guidance.prepare(cond) if guidance is not None else None
        use_cfg = cfg_scale != 1.0
        if use_cfg:
            from core.diffusion.denoiser import EncodedConditions

            encoded2 = EncodedConditions(torch.cat([encoded.object, encoded.object]),
                                         torch.cat([encoded.character, encoded.character]))
            drop = torch.cat([torch.zeros(num_samples, dtype=torch.bool), torch.ones(num_samples, dtype=torch.bool)])

        start = model.normalize(cond.start_pose)[:, None]

        def predict(x_t: torch.Tensor, t: int) -> torch.Tensor:
            k = torch.full((x_t.shape[0],), t, dtype=torch.long)
            if not use_cfg:
                out = model.forward_encoded(x_t, k, encoded)
            else:
                both = model.forward_encoded(torch.cat([x_t, x_t]), torch.cat([k, k]), encoded2, drop)
                cond_out, uncond_out = both[:num_samples], both[num_samples:]
                out = uncond_out + cfg_scale * (cond_out - uncond_out)
            # the first pose is known (the start pose condition): keep it (inpainting)
            return torch.cat([start.to(out.dtype), out[:, 1:]], dim=1)

        def with_start(x0: torch.Tensor) -> torch.Tensor:
            # scored with the known first pose in place: the loop puts it back after every
            # step, so a gradient on frame 0 would be undone (and, through the integrated
            # root path, move the whole motion)
            return model.denormalize(torch.cat([start.to(x0.dtype), x0[:, 1:]], dim=1))

        def objective(x0: torch.Tensor) -> torch.Tensor:
            return guidance.objective(with_start(x0), cond, prepared)

        shape = (num_samples, cfg.frames, cfg.state_size)
        x = torch.randn(shape, generator=generator)
        pairs = plan.pairs()
        for i, (t, s) in enumerate(pairs):
            gc = guidance.config if guidance is not None else None
            active = gc is not None and gc.alpha > 0 and gc.min_step <= t <= gc.max_step
            if active and gc.gradient == "input":
                with torch.enable_grad():
                    x_in = x.detach().requires_grad_(True)
                    x0_hat = predict(x_in, t)
                    g0 = objective(x0_hat)
                    (grad,) = torch.autograd.grad(g0.sum(), x_in)
                x0 = x0_hat.detach() - (gc.alpha * step_scale(g0.detach(), grad, gc))[:, None, None] * grad
            else:
                with torch.no_grad():
                    x0 = predict(x, t)
                if active:
                    x0 = descend_x0(x0, objective, gc)
            x0 = torch.cat([start.to(x0.dtype), x0[:, 1:]], dim=1)  # guidance may not move the known first pose
            _check_finite(x0, "the clean-motion estimate", t)
            noise = torch.randn(shape, generator=generator) if plan.eta > 0 and s >= 0 else None
            with torch.no_grad():
                x = plan.step(x0.detach(), x, t, s, noise)
            _check_finite(x, "the noisy motion", t)
            yield SamplerStep(i + 1, len(pairs), t)

        states = model.denormalize(x.detach())
        if guidance is not None:
            with torch.no_grad():
                scores = guidance.score(with_start(x.detach()), cond, prepared)
            _check_finite(scores, "the candidates' scores", 0)
        else:
            scores = torch.zeros(num_samples)
        return SampleResult(states, scores, int(torch.argmin(scores)))
    finally:
        model.train(was_training)


def sample_guided(
    model: Denoiser,
    conditions: Conditions,
    plan: SamplingPlan,
    guidance=None,
    cfg_scale: float = 1.0,
    num_samples: int = 10,
    generator: torch.Generator | None = None,
    progress: Callable[[int, int], bool | None] | None = None,
) -> SampleResult:
    """Run ``sample_guided_steps`` to the end. ``progress(done, total)`` is called after
    every step; returning False cancels (``CancelledError``)."""
    return run_to_end(sample_guided_steps(model, conditions, plan, guidance, cfg_scale, num_samples, generator), progress)


def run_to_end(loop, progress: Callable[[int, int], bool | None] | None = None):
    """Drive a stepping generator (items with ``.index`` and ``.total``) to its return
    value; ``progress(done, total)`` after every step, returning False cancels."""
    while True:
        try:
            step = next(loop)
        except StopIteration as stop:
            return stop.value
        if progress is not None and progress(step.index, step.total) is False:
            loop.close()
            raise CancelledError("generation cancelled")
