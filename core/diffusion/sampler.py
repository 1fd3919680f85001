"""The one sampler loop: plan (ancestral or DDIM), classifier-free guidance, guidance
objective, best of N, cancel, NaN check.

``sample_guided_steps`` is the loop, written once, as a generator: it yields a
``SamplerStep`` after every denoising update and returns the ``SampleResult``. A
Blender modal operator can advance it a few steps per timer tick; ``sample_guided``
runs it to the end and calls ``progress(done, total)`` after every step (return False
to cancel -> ``CancelledError``).

Per step, with x_t the current noisy motions (normalised):

    x0_hat   = cfg.predict(M, x_t, t)                           classifier-free guidance
               (its first pose replaced by the start pose: inpainting the known frame)
    x0_tilde = x0_hat - alpha * grad G(x0_hat)                  guidance (optional)
    x_s      = plan.step(x0_tilde, x_t, t, s, noise)            ancestral / DDIM

Each rule is an object the loop is handed: the plan (``schedule.py``: which steps, the
update), classifier-free guidance (``cfg.py``), and the guidance (``core.guidance``: its
objective G, its step policy -- when to guide, the step size, backtracking, and whether
the gradient is taken on x0_hat or, as in the paper, through the denoiser with respect to
x_t -- and the ranking of the final candidates: G plus any penalty it adds).
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass

import torch

from core.diffusion.cfg import ClassifierFreeGuidance
from core.diffusion.conditions import Conditions, distinct_rows
from core.diffusion.denoiser import Denoiser, EncodedConditions
from core.diffusion.on_entries import OnEntries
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
    ranking score (G, plus any contact penalty; zeros without guidance); best: index of
    the lowest score; energies: (N,) G alone (zeros without guidance)."""

    states: torch.Tensor
    scores: torch.Tensor
    best: int
    energies: torch.Tensor


def _check_finite(x: torch.Tensor, what: str, step: int) -> None:
    # a sum is NaN or inf where any element is (or where finite ones overflow it, which
    # is as broken): one reduction instead of a full boolean copy
    if not bool(torch.isfinite(x.sum())):
        raise SamplerError(
            f"the sampler produced NaN or inf in {what} at diffusion step {step}; "
            "lower the guidance strength, or check the weights file"
        )


def sample_guided_steps(
    model: Denoiser,
    conditions: Conditions,
    plan: SamplingPlan,
    guidance=None,
    cfg: ClassifierFreeGuidance = ClassifierFreeGuidance(),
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
    config = model.config
    cond = conditions.expand(num_samples).to(torch.float32)
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            prepared_cfg = cfg.prepare(encode_once(model, cond), num_samples)
        prepared = guidance.prepare(cond) if guidance is not None else None
        policy = guidance.policy if guidance is not None else None
        start = model.normalize(cond.start_pose)[:, None]

        def predict(x_t: torch.Tensor, t: int) -> torch.Tensor:
            k = torch.full((x_t.shape[0],), t, dtype=torch.long)
            out = cfg.predict(model, x_t, k, prepared_cfg)
            # the first pose is known (the start pose condition): keep it (inpainting)
            return torch.cat([start.to(out.dtype), out[:, 1:]], dim=1)

        def with_start(x0: torch.Tensor) -> torch.Tensor:
            # scored with the known first pose in place: the loop puts it back after every
            # step, so a gradient on frame 0 would be undone (and, through the integrated
            # root path, move the whole motion)
            return model.denormalize(torch.cat([start.to(x0.dtype), x0[:, 1:]], dim=1))

        def objective(x0: torch.Tensor) -> torch.Tensor:
            return guidance.objective(with_start(x0), cond, prepared)

        def local_model(x0: torch.Tensor):
            # the guidance's cheaper model of G near x0 (used where its policy asks), on the
            # few entries of x it reads where the guidance says which (``OnEntries``)
            on_entries = getattr(guidance, "local_objective_on_entries", None)
            local = on_entries(with_start(x0), cond, prepared) if on_entries is not None else None
            if local is not None:
                mean, std = (local.entries.pack(v.to(x0.dtype).expand(1, *x0.shape[1:]))
                             for v in (model.state_mean, model.state_std))
                return OnEntries(local.entries.pack, local.entries.unpack,
                                 lambda packed: local.objective(torch.addcmul(mean, packed, std)))
            model_at = guidance.local_objective(with_start(x0), cond, prepared)
            return lambda x: model_at(with_start(x))

        has_local = guidance is not None and hasattr(guidance, "local_objective")

        shape = (num_samples, config.frames, config.state_size)
        x = torch.randn(shape, generator=generator)
        pairs = plan.pairs()
        for i, (t, s) in enumerate(pairs):
            active = policy is not None and policy.active(t)
            if active and policy.through_denoiser:
                with torch.enable_grad():
                    x_in = x.detach().requires_grad_(True)
                    x0_hat = predict(x_in, t)
                    g0 = objective(x0_hat)
                    (grad,) = torch.autograd.grad(g0.sum(), x_in)
                x0 = policy.step_from_gradient(x0_hat.detach(), g0.detach(), grad)
            else:
                with torch.no_grad():
                    x0 = predict(x, t)
                if active:
                    x0 = policy.descend(x0, objective, local_model if has_local else None)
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
                ranked = guidance.rank(with_start(x.detach()), cond, prepared)
            scores, energies = ranked.score, ranked.energy
            _check_finite(scores, "the candidates' scores", 0)
        else:
            scores = energies = torch.zeros(num_samples)
        return SampleResult(states, scores, int(torch.argmin(scores)), energies)
    finally:
        model.train(was_training)


def encode_once(model: Denoiser, cond: Conditions) -> EncodedConditions:
    """The denoiser's condition tokens, computed once per distinct row of ``cond`` (the
    candidates share their object: its PointNet pass is most of the encoding)."""
    first, which = distinct_rows(*cond.tensors())
    if len(first) == cond.batch_size:
        return model.encode_conditions(cond)
    encoded = model.encode_conditions(cond.index(first))
    return EncodedConditions(encoded.object[which], encoded.character[which])


def sample_guided(
    model: Denoiser,
    conditions: Conditions,
    plan: SamplingPlan,
    guidance=None,
    cfg: ClassifierFreeGuidance = ClassifierFreeGuidance(),
    num_samples: int = 10,
    generator: torch.Generator | None = None,
    progress: Callable[[int, int], bool | None] | None = None,
) -> SampleResult:
    """Run ``sample_guided_steps`` to the end. ``progress(done, total)`` is called after
    every step; returning False cancels (``CancelledError``)."""
    return run_to_end(sample_guided_steps(model, conditions, plan, guidance, cfg, num_samples, generator), progress)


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
