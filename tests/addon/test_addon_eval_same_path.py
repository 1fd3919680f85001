"""The evaluation measures what the add-on does (issue 14): the same scene and seed give
the same candidates through Generate (the add-on's job, the product's generator, real
weights) and through ``python -m core eval``'s scene runner (``--front auto``: the
object's canonical frame is the world, only the mesh is given, as in the add-on)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import test_addon_helpers
from test_addon_helpers import REPO, add_chair, bpy, bpy_exit_guard, fresh_scene  # noqa: F401

pytestmark = pytest.mark.skipif(not (REPO / "core" / "weights" / "sit" / "denoiser.pt").is_file(),
                                reason="no trained weights in core/weights")


@pytest.fixture
def real_generator():
    test_addon_helpers.USE_STANDIN[0] = False
    yield
    test_addon_helpers.USE_STANDIN[0] = True


@pytest.mark.parametrize("action, kind, seed", [("sit", "armchair", 3), ("lift", "box", 5)])
def test_generate_and_the_evaluation_give_the_same_candidates(real_generator, action, kind, seed):
    from core.factory.evaluation.protocol import EvalRun, run_scene
    from core.factory.evaluation.scenes import TestScene
    from core.generate import load_models
    from core.motion.canonical import FloorTransform
    from core.skeleton import Skeleton
    from nifty_blender import job as job_mod

    fresh_scene()
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    rig.location = (1.2, -2.6, 0.0)
    rig.rotation_euler = (0.0, 0.0, math.radians(25.0))
    obj, _ = add_chair((0.0, 0.0, 0.0), 0.0, kind=kind)   # the object's canonical frame is the world
    bpy.context.view_layer.update()
    s = bpy.context.scene.nifty
    s.target, s.character, s.object_front = obj, rig, "AUTO"
    s.candidates, s.steps, s.seed = 3, 3, seed
    generate = job_mod.new_job(bpy.context, action, generator=job_mod.nifty_steps)
    generate.run()
    addon = generate.result
    inputs = generate.inputs
    assert np.allclose(inputs.start_xy, (1.2, -2.6), atol=0.05)  # where the character stands

    # the evaluation's scene for the same placement: the person's canonical frame at the
    # character's start, the object where it stands, the default start pose of its skeleton
    loaded = load_models(action)
    models = replace(loaded, settings=replace(loaded.settings, steps=int(inputs.steps or loaded.settings.steps), guidance=float(inputs.guidance),
                                              cfg=float(inputs.cfg)))
    skeleton = Skeleton.from_bone_lengths(np.asarray(inputs.bone_lengths))
    world_from_person = FloorTransform(math.radians(inputs.facing_deg), tuple(inputs.start_xy)).matrix()
    scene = TestScene(np.asarray(inputs.vertices, np.float64), np.asarray(inputs.faces, np.int64),
                      np.linalg.inv(world_from_person), models.start_pose.state(skeleton).numpy(),
                      np.asarray(skeleton.offsets, np.float32), kind, "addon")
    evaluated = run_scene(models, scene, action, EvalRun(samples=3, seed=seed, front="auto"), 0)

    assert evaluated.fronts == addon.fronts and evaluated.best == addon.best
    np.testing.assert_allclose(evaluated.scores, addon.scores, rtol=1e-4, atol=1e-6)
    # the add-on finishes the feet when it keys (Clean Up Feet), the evaluation in the path: the same pass
    from core.generate.finish import finish_motion

    for a, b in zip(evaluated.motions, addon.motions):
        np.testing.assert_allclose(a.joints(), finish_motion(b, action, inputs.vertices, inputs.faces).motion.joints(),
                                   atol=1e-4)
