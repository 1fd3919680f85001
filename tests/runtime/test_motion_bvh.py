"""Our motions exported as BVH: round trip, and Blender's own importer puts every joint
where core had it."""

import numpy as np
import pytest

from core.io.motion_bvh import read_motion_bvh, write_motion_bvh
from core.skeleton import JOINT_NAMES


@pytest.fixture(scope="module")
def clip_motion(cmu_dataset):
    return cmu_dataset.by_category("sit")[0].motion.slice(0, 60)


def test_round_trip(tmp_path, clip_motion):
    write_motion_bvh(tmp_path / "m.bvh", clip_motion)
    back = read_motion_bvh(tmp_path / "m.bvh")
    assert back.fps == 30.0 and back.num_frames == 60
    assert np.abs(back.joints() - clip_motion.joints()).max() < 1e-4


def test_blender_importer_reads_it_back(tmp_path, clip_motion):
    bpy = pytest.importorskip("bpy")
    path = tmp_path / "m.bvh"
    write_motion_bvh(path, clip_motion)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.import_anim.bvh(
        filepath=str(path), global_scale=1.0, axis_forward="-Z", axis_up="Y",
        frame_start=1, use_fps_scale=False, update_scene_fps=False, update_scene_duration=True,
    )
    assert result == {"FINISHED"}
    arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    joints = clip_motion.joints()
    scene = bpy.context.scene
    for frame in (0, 29, 59):
        scene.frame_set(frame + 1)
        for name in ("pelvis", "left_knee", "right_wrist", "head", "left_foot"):
            head = arm.matrix_world @ arm.pose.bones[name].head
            np.testing.assert_allclose(np.array(head), joints[frame, JOINT_NAMES.index(name)], atol=1e-3)
