"""The generation path, the one entry point every user-facing caller uses (``path.py``).

    request.py    GenerationRequest, GenerationResult, the limits the models know
    settings.py   GenerationSettings: the one settings class (a weights folder's defaults.json)
    models.py     InteractionModels, load_models: a weights folder, loaded once
    scene.py      a request -> the sampler's conditions (object frames, points, person, start)
    path.py       generate_interaction(_steps): conditions -> sampler -> ranking -> recovery
"""

from core.generate.models import InteractionModels, load_models
from core.generate.path import generate_interaction, generate_interaction_steps, sampling_plan
from core.generate.request import (FRONTS, MAX_OBJECT_M, MAX_START_DISTANCE_M, MIN_OBJECT_M, GenerationRequest,
                                   GenerationResult)
from core.generate.scene import check_mesh, object_frame_matrix, prepare_scene
from core.generate.settings import GenerationSettings

__all__ = [
    "FRONTS", "MAX_OBJECT_M", "MAX_START_DISTANCE_M", "MIN_OBJECT_M", "GenerationRequest", "GenerationResult",
    "GenerationSettings", "InteractionModels", "check_mesh", "generate_interaction", "generate_interaction_steps",
    "load_models", "object_frame_matrix", "prepare_scene", "sampling_plan",
]
