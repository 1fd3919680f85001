"""The Cond. VAE on the evaluation's scenes, scored as the generation path's rows are.

Each scene's request is the one ``core.factory.evaluation`` makes for NIFTY; its
conditions come from the generation path's own scene preparation
(``core.generate.scene.prepare_scene``: the same object points, R_o, skeleton and start
pose), the VAE decodes one motion per request from z ~ N(0, I) seeded by the scene's
seed, and the motion goes through the same recovery (``motions_from_states``), world
frame and finishing (``core.generate.finish``: soles on the floor, a sit on its seat)
as every candidate of the path. No guidance and no ranking: one sample.
"""

from __future__ import annotations

import time

import torch

from core.factory.baselines.cvae import CondVAE
from core.factory.evaluation.protocol import EvalRun, SceneResult, _metrics
from core.factory.evaluation.scenes import TestScene
from core.factory.metrics.object_geometry import object_geometry
from core.generate import InteractionModels
from core.generate.finish import finish_motion
from core.generate.scene import prepare_scene
from core.motion.motion import Motion
from core.motion.recovery import motions_from_states


def generate_cvae(model: CondVAE, models: InteractionModels, scene: TestScene, action: str, seed: int,
                  front: str = "given", finish: bool = True) -> Motion:
    """One Cond. VAE motion for a scene, world frame of the scene's request."""
    request = scene.request(action, seed, 1, front)
    prepared = prepare_scene(request, models)
    states = model.sample(prepared.conditions.index(slice(0, 1)), torch.Generator().manual_seed(seed))
    motion = motions_from_states(states, prepared.skeleton, frame_from_person=prepared.world_from_person.matrix())[0]
    if finish and request.finish_feet:
        motion = finish_motion(motion, action, request.vertices, request.faces, models.settings.settle_seat).motion
    return motion


def evaluate_cvae_scenes(model: CondVAE, models: InteractionModels, scenes: list[TestScene], action: str,
                         run: EvalRun, log=None, anchors=None) -> list[SceneResult]:
    """Every scene's one Cond. VAE motion, scored (``SceneResult.first`` = ``best``)."""
    out = []
    for i, scene in enumerate(scenes):
        t0 = time.perf_counter()
        motion = generate_cvae(model, models, scene, action, run.seed + i, run.front)
        seconds = time.perf_counter() - t0
        m = _metrics(motion, scene, action, run, object_geometry(scene.vertices, scene.faces), anchors)
        out.append(SceneResult(m, m, float("nan"), float("nan"), seconds, None, True, scene.kind))
        if log and ((i + 1) % 10 == 0 or i + 1 == len(scenes)):
            log(f"  Cond. VAE {i + 1}/{len(scenes)} scenes")
    return out
