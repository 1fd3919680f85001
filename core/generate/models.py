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
from core.diffusion.weights import load_denoiser, load_distilled_timesteps, load_schedule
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
#: the distilled denoiser's name in a weights folder (``python -m core train distill``)
DISTILLED = "denoiser_distilled"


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

    def sampler(self, settings: GenerationSettings | None = None) -> tuple[Denoiser, SamplingPlan]:
        """The denoiser and the plan ``settings`` (default these weights') sample with:
        the distilled denoiser on its own timesteps where the settings ask for it and for
        that many steps; otherwise the reference denoiser, ancestral or on ``steps``
        evenly spaced DDIM steps."""
        s = settings or self.settings
        if s.ancestral:
            return self.denoiser, SamplingPlan.ancestral(self.schedule)
        if s.distilled and self.distilled is not None and s.steps == len(self.distilled_timesteps):
            return self.distilled, SamplingPlan(self.distilled_timesteps, 0.0, self.schedule)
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
    distilled = (load_denoiser(folder, DISTILLED), load_distilled_timesteps(folder, DISTILLED)) if settings.distilled else (None, ())
    return InteractionModels(load_denoiser(folder), load_field(folder, field_name), load_start_pose(folder), settings,
                             load_schedule(folder), anchor_field, *distilled)
