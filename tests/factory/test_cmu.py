"""The CMU loader on the real shared clips."""

import numpy as np
import pytest
import torch

from core.errors import MocapError
from core.io.bvh import read_bvh
from core.factory.mocap.cmu import ClipInfo, cmu_joint_positions, load_cmu_clip, motion_from_cmu_bvh, read_manifest
from core.motion import Motion
from core.motion.canonical import canonicalize
from core.motion.pose_state import motion_from_pose_state, pose_state_from_motion
from core.motion.resample import resample
from core.skeleton import FOOT_JOINTS

SAMPLE = ["sit/13_01.bvh", "lift/22_20.bvh", "locomotion/07_05.bvh", "idle/141_20.bvh", "sit/111_09.bvh"]


def test_whole_set_loads(cmu_dataset):
    assert len(cmu_dataset.clips) >= 280
    assert len(cmu_dataset.clips) + len(cmu_dataset.rejected) == 297
    assert cmu_dataset.total_minutes >= 50
    assert all(r.reason for r in cmu_dataset.rejected)
    for clip in cmu_dataset.clips:
        assert clip.motion.fps == 30.0
        assert clip.info.category and clip.info.subject
        assert clip.bone_lengths.shape == (21,)


def test_cache_reloads_identically(cmu_dir, cmu_dataset, tmp_path):
    from core.factory.mocap.cached_set import load_mocap_dataset
    from tests.conftest import _cache_dir

    again = load_mocap_dataset(cmu_dir, _cache_dir())
    assert [c.info for c in again.clips] == [c.info for c in cmu_dataset.clips]
    np.testing.assert_array_equal(again.clips[3].motion.rotations, cmu_dataset.clips[3].motion.rotations)


def test_cache_rebuilds_when_sources_change(tmp_path, cmu_dir):
    from core.factory.mocap.cached_set import load_mocap_dataset

    src = tmp_path / "mocap" / "sit"
    src.mkdir(parents=True)
    (src / "13_01.bvh").write_bytes((cmu_dir / "sit" / "13_01.bvh").read_bytes())
    first = load_mocap_dataset(tmp_path / "mocap", tmp_path / "cache")
    assert len(first.clips) == 1 and len(list((tmp_path / "cache").glob("*.npz"))) == 1
    (src / "13_02.bvh").write_bytes((cmu_dir / "sit" / "13_02.bvh").read_bytes())
    second = load_mocap_dataset(tmp_path / "mocap", tmp_path / "cache")
    assert len(second.clips) == 2 and len(list((tmp_path / "cache").glob("*.npz"))) == 2


@pytest.mark.parametrize("path", SAMPLE)
def test_fk_reproduces_bvh_joint_positions(cmu_dir, path):
    bvh = read_bvh(cmu_dir / path)
    motion = motion_from_cmu_bvh(bvh)
    err = np.abs(motion.joints() - cmu_joint_positions(bvh)).max()
    assert err < 1e-3


@pytest.mark.parametrize("path", SAMPLE[:3])
def test_floor_is_at_zero_and_z_is_up(cmu_dir, path):
    info = ClipInfo(path, "x", "x", path.split("/")[0], "")
    clip = load_cmu_clip(cmu_dir, info)
    joints = clip.motion.joints()
    lowest = joints[:, list(FOOT_JOINTS), 2].min(-1)
    assert abs(np.percentile(lowest, 5)) < 5e-3  # estimated at 24 fps, checked at 30
    assert (joints[:, 15, 2] > joints[:, 0, 2]).mean() > 0.95  # head above pelvis


def test_floor_offset_clip(cmu_dir):
    # The README: in sit/111_09 the feet rest at about -21 cm.
    clip = load_cmu_clip(cmu_dir, ClipInfo("sit/111_09.bvh", "111_09", "111", "sit", ""))
    assert -0.26 < clip.floor_height_m < -0.16


def test_pose_state_round_trip_on_real_clips(cmu_dataset):
    for clip in cmu_dataset.by_category("sit", "lift", "locomotion")[::40]:
        m, _ = canonicalize(clip.motion.slice(0, 150))
        state = pose_state_from_motion(torch.from_numpy(m.rotation_matrices()), torch.from_numpy(m.root_translation), m.skeleton.offsets, m.fps)
        rot, root = motion_from_pose_state(state, m.fps)
        back = Motion.from_matrices(rot.numpy(), root.numpy(), m.skeleton)
        assert np.abs(back.joints() - m.joints()).max() < 1e-3
        assert np.abs(root.numpy() - m.root_translation).max() < 1e-2
        # float32, as the models see it, must still hold the path within 1 cm
        rot32, root32 = motion_from_pose_state(state.float(), m.fps)
        assert np.abs(root32.numpy() - m.root_translation).max() < 1e-2


def test_resampling_real_clip_keeps_shared_instants(cmu_dir):
    bvh = read_bvh(cmu_dir / "sit/13_01.bvh")
    m24 = motion_from_cmu_bvh(bvh)
    m30 = resample(m24, 30.0)
    n = min(len(m30.joints()[::5]), len(m24.joints()[::4]))
    assert np.abs(m30.joints()[::5][:n] - m24.joints()[::4][:n]).max() < 1e-3


def test_manifest_and_errors(tmp_path, cmu_dir):
    infos = read_manifest(cmu_dir)
    assert len(infos) == 297 and {i.category for i in infos} >= {"sit", "lift", "locomotion"}
    with pytest.raises(MocapError):
        read_manifest(tmp_path / "missing")
    # A BVH that is not a CMU skeleton
    (tmp_path / "x.bvh").write_text(
        "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n"
        "End Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 30\nFrame Time: 0.04\n" + "0 0 0\n" * 30
    )
    with pytest.raises(MocapError, match="missing joints"):
        load_cmu_clip(tmp_path, ClipInfo("x.bvh", "x", "x", "x", ""))


def test_the_default_mocap_folder_is_the_shared_one_beside_the_repository(cmu_dir, monkeypatch):
    from core.factory.mocap.cached_set import default_mocap_dir

    monkeypatch.delenv("NIFTY_MOCAP_DIR", raising=False)
    assert default_mocap_dir() is not None and default_mocap_dir().resolve() == cmu_dir.resolve()
