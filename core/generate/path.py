"""THE generation path: request -> conditions -> the one sampler (classifier-free
guidance, guidance) -> recovery, world frame, smoothed in time (``smooth.py``) -> ranking
(the sampler's, plus the approach's collisions: ``collision.py``, jumps: ``jumps.py``, a lift's hands: ``hands.py``) -> finishing (``finish.py``: the soles on the
floor, planted feet held, a sit put on its seat), each candidate when it is first read
(``FinishedOnAccess``: the best one is what callers key or score; the rest cost nothing
until asked for). The Blender add-on, the batch
runner, the preview, ``python -m core sample``, the demo and the evaluation all call it.

    request = GenerationRequest(action="sit", vertices=V, faces=T, start_xy=(2.0, -1.0), facing_deg=90.0)
    result = generate_interaction(request, progress=lambda done, total: True)
    result.motions[result.best]            # a Motion in the world frame, 30 fps

or, for a modal operator that runs a few sampler steps per timer tick::

    loop = generate_interaction_steps(request)
    ... next(loop) per step (SamplerStep) ...; StopIteration.value is the GenerationResult
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence

import numpy as np
import torch

from core.diffusion.cfg import ClassifierFreeGuidance
from core.diffusion.sampler import SamplerStep, run_to_end, sample_guided_steps
from core.diffusion.schedule import SamplingPlan
from core.generate.collision import collision_penalty
from core.generate.finish import finish_motion
from core.generate.hands import hands_penalty
from core.generate.jumps import jump_penalty
from core.generate.limits import check_request
from core.generate.models import InteractionModels, load_models, request_weights_dir
from core.generate.request import GenerationRequest, GenerationResult
from core.generate.scene import is_raised, prepare_scene
from core.generate.settings import GenerationSettings
from core.generate.smooth import SmoothingConfig, smooth_motions
from core.motion.motion import Motion
from core.motion.recovery import motions_from_states


class FinishedOnAccess(Sequence):
    """The candidates, each finished (``finish.py``, ~17 ms a motion) the first time it
    is read and kept: the caller that keys or scores the best one pays for that one (the
    add-on, batch, the evaluation), one that reads them all (``sample``'s
    candidate_joints) for all. ``raw(i)``: candidate i before finishing (smoothed, as ranked)."""

    def __init__(self, motions: tuple[Motion, ...], finish: Callable[[Motion], Motion]):
        self._raw = tuple(motions)
        self._finish = finish
        self._done: dict[int, Motion] = {}

    def __len__(self) -> int:
        return len(self._raw)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return tuple(self[i] for i in range(*index.indices(len(self))))
        i = range(len(self._raw))[index]
        if i not in self._done:
            self._done[i] = self._finish(self._raw[i])
        return self._done[i]

    def raw(self, index: int) -> Motion:
        return self._raw[index]

    @property
    def finished_count(self) -> int:
        return len(self._done)


def sampling_plan(settings: GenerationSettings, models: InteractionModels) -> SamplingPlan:
    """The plan the settings ask for, on the denoiser's own noise schedule
    (``InteractionModels.sampler``: the distilled denoiser's own timesteps where it samples)."""
    return models.sampler(settings)[1]


def generate_interaction_steps(
    request: GenerationRequest, models: InteractionModels | None = None,
) -> Generator[SamplerStep, None, GenerationResult]:
    """The stepping form: yields after every sampler step, returns the result.
    ``models``: default the request's weights folder (cached); the evaluation passes
    variants (another field, other settings) of the same weights."""
    check_request(request)  # before loading anything: the settings' ranges, the action
    models = models or load_models(request.action, request_weights_dir(
        request.action, request.weights_dir, is_raised(request.vertices)))
    scene = prepare_scene(request, models)
    settings = models.settings.overridden_by(request)
    guidance = models.guidance(settings)
    generator = torch.Generator().manual_seed(request.seed)
    denoiser, plan = models.sampler(settings)
    result = yield from sample_guided_steps(
        denoiser, scene.conditions, plan, guidance,
        ClassifierFreeGuidance(settings.cfg), request.num_samples, generator,
    )
    # smoothed in time before anything looks at them (smooth.py: the patches' stutter; a
    # jump the sampler left is then seen by the ranking as the in-between poses it becomes)
    smoothing = SmoothingConfig(sigma_s=settings.smooth_s)
    motions = smooth_motions(motions_from_states(result.states, scene.skeleton,
                                                 frame_from_person=scene.world_from_person.matrix()), smoothing)
    # ranked by the approach too: a candidate that walks through the object loses (collision.py)
    # and by their fastest moment: a candidate that jumps loses (jumps.py); a lift by its
    # hands: both on the object, from opposite sides (hands.py)
    scores = (result.scores.numpy().astype(np.float64)
              + collision_penalty(motions, request.vertices, request.faces, settings.collision_weight)
              + jump_penalty(motions, settings.jump_weight, settings.jump_speed)
              + hands_penalty(motions, request.vertices, request.faces, request.action, settings.hands_weight,
                              settings.hands_tolerance))
    if request.finish_feet:
        def finish(m: Motion) -> Motion:
            return finish_motion(m, request.action, request.vertices, request.faces, settings.settle_seat).motion

        motions = FinishedOnAccess(motions, finish)
    return GenerationResult(motions, scores, int(np.argmin(scores)), scene.fronts,
                            result.energies.numpy().astype(np.float64), scene.world_from_objects)


def generate_interaction(
    request: GenerationRequest,
    progress: Callable[[int, int], bool | None] | None = None,
    models: InteractionModels | None = None,
) -> GenerationResult:
    """Generate candidates; ``progress(done, total)`` after every step, False cancels."""
    return run_to_end(generate_interaction_steps(request, models), progress)
