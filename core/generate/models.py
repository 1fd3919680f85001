"""What a weights folder holds for one action: the denoiser and its noise schedule, the
interaction field, the start pose and the settings -- loaded once, hash-checked."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

from torch import nn

from core.diffusion.denoiser import Denoiser
from core.diffusion.schedule import NoiseSchedule, SamplingPlan
from core.diffusion.start_pose import StartPose, load_start_pose
from core.diffusion.stepwise import StepwiseDenoiser
from core.diffusion.weights import (DISTILLED, load_denoiser, load_distilled_teacher_timesteps,
                                    load_distilled_timesteps, load_schedule)
from core.errors import InputError
from core.field.weights import load_field
from core.generate.settings import GenerationSettings
from core.guidance import interaction_guidance

WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
ACTIONS = ("sit", "lift")
#: the weights folder for a lift of an object standing on a table or shelf (issue 16): the
#: lift weights fine-tuned on raised boxes too; floor objects keep ``lift`` (each where its
#: model card's per-kind table says it is better)
RAISED_LIFT = "lift_raised"


@dataclass(frozen=True)
class InteractionModels:
    denoiser: Denoiser
    field: nn.Module
    start_pose: StartPose
    settings: GenerationSettings
    schedule: NoiseSchedule = NoiseSchedule()
    anchor_field: nn.Module | None = None   # the nearest-anchor field, when settings.anchor_weight > 0
    distilled: Denoiser | None = None       # the distilled denoiser, when settings.distilled
    distilled_timesteps: tuple[int, ...] = ()  # ... and the timesteps it was distilled for
    distilled_teacher_timesteps: tuple[int, ...] = ()  # ... and its teacher's plan it halves

    def distilled_plan(self, first: int = 0) -> tuple[tuple[int, ...], nn.Module]:
        """The timesteps and the model of the distilled plan: the distilled denoiser on all of
        its steps (``first`` 0 or more than it has), or on its ``first`` steps and then the
        teacher on the rest of its own plan (each student step stands for two of the teacher's)."""
        student, teacher = self.distilled_timesteps, self.distilled_teacher_timesteps
        if first <= 0 or first >= len(student) or len(teacher) <= 2 * first or teacher[2 * first] != student[first]:
            return student, self.distilled
        ts = student[:first] + teacher[2 * first:]
        by_step = {t: 0 for t in student[:first]} | {t: 1 for t in teacher[2 * first:]}
        return ts, StepwiseDenoiser([self.distilled, self.denoiser], by_step)

    def sampler(self, settings: GenerationSettings | None = None) -> tuple[nn.Module, SamplingPlan]:
        """The denoiser and the plan ``settings`` (default these weights') sample with:
        the distilled denoiser on its own timesteps where the settings ask for it and for
        that many steps; otherwise the reference denoiser, ancestral or on ``steps``
        evenly spaced DDIM steps."""
        s = settings or self.settings
        if s.ancestral:
            return self.denoiser, SamplingPlan.ancestral(self.schedule)
        if s.distilled and self.distilled is not None:
            timesteps, model = self.distilled_plan(s.distilled_steps)
            if s.steps == len(timesteps):
                return model, SamplingPlan(timesteps, 0.0, self.schedule)
        if s.timesteps and s.steps == len(s.timesteps):
            return self.denoiser, SamplingPlan(tuple(s.timesteps), 0.0, self.schedule)
        return self.denoiser, SamplingPlan.ddim(self.schedule, steps=s.steps)

    def guidance(self, settings: GenerationSettings | None = None):
        """The guidance these weights (and ``settings``, default theirs) ask for
        (``core.guidance.interaction_guidance``)."""
        s = settings or self.settings
        anchor_field = self.anchor_field if s.anchor_weight > 0 else None
        return interaction_guidance(self.field, s.guidance_config(), anchor_field, s.anchor_weight,
                                    contact=s.contact())


def weights_folder(action: str, weights_dir: str | None = None) -> Path:
    if action not in ACTIONS:
        raise InputError(f"action must be 'sit' or 'lift', got {action!r}")
    return Path(weights_dir) if weights_dir else WEIGHTS_DIR / action


def request_weights_dir(action: str, weights_dir: str | None, raised: bool) -> str | None:
    """The weights folder a request runs on: its own when it names one, else for the lift
    of a raised object the shipped :data:`RAISED_LIFT` folder, else None (the action's)."""
    if weights_dir:
        return weights_dir
    if action == "lift" and raised and (WEIGHTS_DIR / RAISED_LIFT).is_dir():
        return str(WEIGHTS_DIR / RAISED_LIFT)
    return None


@functools.lru_cache(maxsize=4)
def load_models(action: str, weights_dir: str | None = None, field_name: str = "field") -> InteractionModels:
    """The denoiser, its schedule, the field, the start pose and the settings of an
    action (hash-checked, cached)."""
    folder = weights_folder(action, weights_dir)
    settings = GenerationSettings.read(folder)
    anchor_field = load_field(folder, "field_nearest_anchor") if settings.anchor_weight > 0 else None
    distilled = ((load_denoiser(folder, DISTILLED), load_distilled_timesteps(folder, DISTILLED),
                  load_distilled_teacher_timesteps(folder, DISTILLED)) if settings.distilled else (None, (), ()))
    return InteractionModels(load_denoiser(folder), load_field(folder, field_name), load_start_pose(folder), settings,
                             load_schedule(folder), anchor_field, *distilled)
