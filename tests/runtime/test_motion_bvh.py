"""Our motions exported as BVH: round trip, and Blender's own importer puts every joint
where core had it; metres by default, centimetres on request, End Sites on the leaves;
and the add-on's export writes the very file the CLI's writer does (one BVH writer)."""

import numpy as np
import pytest

from core.io.bvh import read_bvh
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


def test_units_and_end_sites(tmp_path, clip_motion):
    write_motion_bvh(tmp_path / "m.bvh", clip_motion)
    write_motion_bvh(tmp_path / "cm.bvh", clip_motion, units="cm")
    metres, centimetres = read_bvh(tmp_path / "m.bvh"), read_bvh(tmp_path / "cm.bvh")
    ends = [j for j in metres.joints if j.is_end_site]
    assert len(ends) == 5  # the toes, the head, the wrists
    np.testing.assert_allclose(centimetres.values[:, :3], 100.0 * metres.values[:, :3], atol=1e-4)
    np.testing.assert_allclose(centimetres.values[:, 3:], metres.values[:, 3:], atol=1e-6)
    np.testing.assert_allclose([j.offset for j in centimetres.joints], [100.0 * np.asarray(j.offset)
                                                                        for j in metres.joints], atol=1e-4)
    assert 0.5 < metres.values[0, 1] < 1.5  # the pelvis about a metre up
    back = read_motion_bvh(tmp_path / "cm.bvh", units="cm")
    assert np.abs(back.joints() - clip_motion.joints()).max() < 1e-4
    with pytest.raises(ValueError, match="units"):
        write_motion_bvh(tmp_path / "x.bvh", clip_motion, units="inch")


def test_addon_export_writes_the_cli_writers_file(tmp_path, clip_motion):
    """The same motion through ``python -m core sample --bvh``'s writer and through the
    add-on's export (batch --bvh): byte for byte the same file."""
    pytest.importorskip("bpy")
    from core.motion.resample import resample
    from nifty_blender.bvh_export import write_bvh

    write_motion_bvh(tmp_path / "cli.bvh", clip_motion)
    write_bvh(clip_motion, str(tmp_path / "addon.bvh"))
    assert (tmp_path / "cli.bvh").read_bytes() == (tmp_path / "addon.bvh").read_bytes()
    # At the scene's frame rate: the CLI writer given the same resampled motion.
    write_motion_bvh(tmp_path / "cli24.bvh", resample(clip_motion, 24.0), units="cm")
    write_bvh(clip_motion, str(tmp_path / "addon24.bvh"), fps=24.0, units="cm")
    assert (tmp_path / "cli24.bvh").read_bytes() == (tmp_path / "addon24.bvh").read_bytes()
