"""The generation path, the one entry point every user-facing caller uses (``path.py``).

    request.py    GenerationRequest, GenerationResult, the limits the models know
    settings.py   GenerationSettings: the one settings class (a weights folder's defaults.json)
    models.py     InteractionModels, load_models: a weights folder, loaded once
    scene.py      a request -> the sampler's conditions (object frames, points, person, start)
    path.py       generate_interaction(_steps): conditions -> sampler -> ranking -> recovery

The names below are imported on first use (PEP 562): ``core.generate.limits`` (the
command line's argument types) does not load torch and the models with them.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "InteractionModels": "models", "load_models": "models",
    "generate_interaction": "path", "generate_interaction_steps": "path", "sampling_plan": "path",
    "FRONTS": "request", "MAX_OBJECT_M": "request", "MAX_START_DISTANCE_M": "request", "MIN_OBJECT_M": "request",
    "GenerationRequest": "request", "GenerationResult": "request",
    "check_mesh": "scene", "is_raised": "scene", "object_frame_matrix": "scene", "prepare_scene": "scene",
    "GenerationSettings": "settings",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'core.generate' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))
