"""Skeleton, FK, mirroring, the 336-number state, canonical frames, resampling, the
motion file format."""

import re

import numpy as np
import pytest
import torch

from core.errors import MotionFormatError
from core.motion import Motion, load_motion_npz, save_motion_npz
from core.motion.canonical import canonicalize, facing_yaw
from core.motion.normalization import NormalizationStats
from core.motion.pose_state import (
    LAYOUT, STATE_SIZE, motion_from_pose_state, pose_state_from_motion, root_rotation_from_positions,
)
from core.motion.resample import resample
from core.rotations import matrix_from_axis_angle, quat_from_axis_angle
from core.skeleton import (
    JOINT_NAMES, MIRROR_INDEX, NUM_JOINTS, PARENTS, Skeleton, forward_kinematics, mirror_motion,
)


def random_motion(frames=40, seed=0, fps=30.0) -> Motion:
    g = np.random.default_rng(seed)
    aa = 0.3 * g.normal(size=(frames, NUM_JOINTS, 3)).cumsum(0) / np.sqrt(frames)
    trans = np.cumsum(0.02 * g.normal(size=(frames, 3)), 0) + [1.0, -2.0, 0.9]
    return Motion(quat_from_axis_angle(aa), trans, Skeleton.template(), fps)


def test_layout_constants():
    assert len(JOINT_NAMES) == 22 and len(PARENTS) == 22
    assert all(PARENTS[j] < j for j in range(1, 22))
    assert JOINT_NAMES[9] == "spine3" and JOINT_NAMES[10] == "left_foot"
    assert [JOINT_NAMES[MIRROR_INDEX[i]] for i in (1, 13, 21, 0)] == ["right_hip", "right_collar", "left_wrist", "pelvis"]


def test_fk_rest_pose_and_batching():
    sk = Skeleton.template()
    rot = torch.eye(3, dtype=torch.float64).expand(2, 5, NUM_JOINTS, 3, 3)
    pos, world = forward_kinematics(rot, torch.zeros(2, 5, 3, dtype=torch.float64), sk.offsets)
    assert pos.shape == (2, 5, 22, 3) and world.shape == (2, 5, 22, 3, 3)
    np.testing.assert_allclose(pos[1, 3].numpy(), sk.rest_positions(), atol=1e-12)


def test_fk_known_answer():
    # Bend the left knee 90 degrees about X: the ankle moves from below the knee to behind/in front.
    sk = Skeleton.template()
    local = np.tile(np.eye(3), (1, NUM_JOINTS, 1, 1))
    local[0, 4] = matrix_from_axis_angle(np.array([np.pi / 2, 0, 0]))
    pos, _ = forward_kinematics(torch.from_numpy(local), torch.zeros(1, 3, dtype=torch.float64), sk.offsets)
    knee, ankle = pos[0, 4].numpy(), pos[0, 7].numpy()
    off = sk.offsets[7]
    np.testing.assert_allclose(ankle - knee, [off[0], -off[2], off[1]], atol=1e-12)


def test_rest_pose_faces_plus_y():
    rest = Skeleton.template().rest_positions()
    assert abs(facing_yaw(rest)) < 0.05
    assert rest[JOINT_NAMES.index("left_hip"), 0] < 0  # person's left is -X


def test_bone_lengths_round_trip():
    sk = Skeleton.template()
    again = Skeleton.from_bone_lengths(sk.bone_lengths)
    np.testing.assert_allclose(again.offsets, sk.offsets, atol=1e-12)
    taller = Skeleton.from_bone_lengths(sk.bone_lengths * 1.1)
    assert taller.pelvis_height() == pytest.approx(sk.pelvis_height() * 1.1)


def test_mirror_twice_is_identity_and_mirrors_positions():
    m = random_motion()
    rot, trans, sk = mirror_motion(m.rotation_matrices(), m.root_translation, m.skeleton)
    mirrored = Motion.from_matrices(rot, trans, sk)
    np.testing.assert_allclose(mirrored.joints()[:, list(MIRROR_INDEX)] * [-1, 1, 1], m.joints(), atol=1e-12)
    rot2, trans2, sk2 = mirror_motion(rot, trans, sk)
    np.testing.assert_allclose(rot2, m.rotation_matrices(), atol=1e-15)
    np.testing.assert_allclose(trans2, m.root_translation)
    np.testing.assert_allclose(sk2.offsets, m.skeleton.offsets)
    # torch in, torch out
    r_t, _, _ = mirror_motion(torch.from_numpy(m.rotation_matrices()), torch.from_numpy(m.root_translation), m.skeleton)
    assert torch.is_tensor(r_t)


def test_canonical_frame():
    m = random_motion()
    c, transform = canonicalize(m)
    j = c.joints()
    np.testing.assert_allclose(j[0, 0, :2], [0, 0], atol=1e-12)
    assert abs(facing_yaw(j[0])) < 1e-9
    back = transform.inverse().apply_motion(c)
    np.testing.assert_allclose(back.joints(), m.joints(), atol=1e-12)
    np.testing.assert_allclose(transform.inverse().matrix() @ transform.matrix(), np.eye(4), atol=1e-12)


def test_pose_state_round_trip():
    m, _ = canonicalize(random_motion(150))
    state = pose_state_from_motion(torch.from_numpy(m.rotation_matrices()), torch.from_numpy(m.root_translation), m.skeleton.offsets, m.fps)
    assert state.shape == (150, STATE_SIZE)
    np.testing.assert_allclose(state[:, LAYOUT.positions].reshape(150, 22, 3).numpy(), m.joints(), atol=1e-12)
    rot, root = motion_from_pose_state(state, m.fps)
    back = Motion.from_matrices(rot.numpy(), root.numpy(), m.skeleton)
    np.testing.assert_allclose(back.joints(), m.joints(), atol=1e-9)


def test_a_consistent_state_keeps_its_root_rotation():
    m, _ = canonicalize(random_motion(150, seed=3))
    offsets = torch.tensor(m.skeleton.offsets)
    state = pose_state_from_motion(torch.from_numpy(m.rotation_matrices()), torch.from_numpy(m.root_translation), offsets, m.fps)
    np.testing.assert_allclose(root_rotation_from_positions(state, offsets).numpy(), m.rotation_matrices()[:, 0], atol=1e-9)
    plain, _ = motion_from_pose_state(state, m.fps)
    checked, _ = motion_from_pose_state(state, m.fps, offsets)
    assert torch.equal(plain, checked)


def test_a_collapsed_root_6d_is_recovered_from_the_positions():
    """A denoiser unsure of the heading shrinks the root's 6D; where its columns lose their
    horizontal part, Gram-Schmidt tips the body over. The position channel still knows."""
    m, _ = canonicalize(random_motion(60, seed=4))
    offsets = torch.tensor(m.skeleton.offsets)
    state = pose_state_from_motion(torch.from_numpy(m.rotation_matrices()), torch.from_numpy(m.root_translation), offsets, m.fps)
    bad = state.clone()
    root6 = bad[20:24, LAYOUT.rotations][:, :6]
    bad[20:24, LAYOUT.rotations.start:LAYOUT.rotations.start + 6] = root6 * 0.05 + torch.tensor([0.0, 0, -0.05, 0, 0, -0.15], dtype=bad.dtype)
    up = lambda rot: rot[:, 0, :, 2]          # noqa: E731  the pelvis's local z axis in the world
    truth = torch.from_numpy(m.rotation_matrices())
    plain, _ = motion_from_pose_state(bad, m.fps)
    tipped = torch.rad2deg(torch.arccos((up(plain[20:24]) * up(truth[20:24])).sum(-1).clamp(-1, 1)))
    assert (tipped > 45).all()                      # the plain recovery tips the body over
    fixed, _ = motion_from_pose_state(bad, m.fps, offsets)
    np.testing.assert_allclose(fixed[20:24, 0].numpy(), truth[20:24, 0].numpy(), atol=1e-9)
    assert torch.equal(fixed[:20], plain[:20]) and torch.equal(fixed[:, 1:], plain[:, 1:])   # only the bad root frames move


def test_a_healthy_root_6d_is_kept_where_the_positions_disagree():
    """Guidance moves the last pose through the rotations, not the position channel: a
    unit-length root 6D 40 degrees off the positions is the one to keep."""
    from core.rotations import sixd_from_matrix

    m, _ = canonicalize(random_motion(30, seed=5))
    offsets = torch.tensor(m.skeleton.offsets)
    state = pose_state_from_motion(torch.from_numpy(m.rotation_matrices()), torch.from_numpy(m.root_translation), offsets, m.fps)
    turned = torch.from_numpy(matrix_from_axis_angle(np.array([0.0, 0.0, np.radians(40.0)]))) @ state.new_tensor(m.rotation_matrices()[-1, 0])
    guided = state.clone()
    guided[-1, LAYOUT.rotations.start:LAYOUT.rotations.start + 6] = sixd_from_matrix(turned)
    rot, _ = motion_from_pose_state(guided, m.fps, offsets)
    np.testing.assert_allclose(rot[-1, 0].numpy(), turned.numpy(), atol=1e-12)


def test_motions_posed_together_are_each_posed_as_alone():
    """``kinematics_together`` (the generation path's candidates, one batch per skeleton)
    keeps what each motion's own forward kinematics gives."""
    from core.motion.motion import kinematics_together

    taller = Skeleton(Skeleton.template().offsets * 1.1)
    made = [random_motion(40, seed=1), random_motion(25, seed=2), random_motion(40, seed=3)]
    made[1] = Motion(made[1].rotations, made[1].root_translation, taller, made[1].fps)
    alone = [Motion(m.rotations, m.root_translation, m.skeleton, m.fps) for m in made]
    kinematics_together(made)
    for together, own in zip(made, alone):
        np.testing.assert_allclose(together.rotation_matrices(), own.rotation_matrices(), rtol=0, atol=1e-15)
        for a, b in zip(together.forward_kinematics(), own.forward_kinematics()):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_states_recovered_into_a_frame_are_the_recovered_motions_moved():
    from core.motion.canonical import FloorTransform
    from core.motion.recovery import motions_from_states, move_motion

    ms = [canonicalize(random_motion(30, seed=s))[0] for s in (6, 7)]
    states = torch.stack([pose_state_from_motion(torch.from_numpy(m.rotation_matrices()), torch.from_numpy(m.root_translation),
                                                 m.skeleton.offsets, m.fps) for m in ms])
    world = FloorTransform(np.radians(125.0), (2.0, -1.5)).matrix()
    moved = motions_from_states(states, ms[0].skeleton, frame_from_person=world)
    for got, person in zip(moved, motions_from_states(states, ms[0].skeleton)):
        want = move_motion(person, world)
        np.testing.assert_allclose(got.joints(), want.joints(), atol=1e-12)
        np.testing.assert_allclose(got.rotations, want.rotations, atol=1e-12)


def test_pose_state_batched_and_differentiable():
    ms = [canonicalize(random_motion(20, seed=s))[0] for s in range(3)]
    rot = torch.stack([torch.from_numpy(m.rotation_matrices()) for m in ms])
    trans = torch.stack([torch.from_numpy(m.root_translation) for m in ms])
    state = pose_state_from_motion(rot, trans, ms[0].skeleton.offsets, 30.0).requires_grad_(True)
    assert state.shape == (3, 20, 336)
    _, root = motion_from_pose_state(state, 30.0)
    root[:, -1, :2].sum().backward()
    # Moving the last frame's root must pull on every frame's root velocity (the whole path).
    grad_v = state.grad[:, 1:, LAYOUT.root_velocity][..., :2]
    assert (grad_v.abs() > 0).all()


def test_resample_keeps_shared_instants():
    m24 = random_motion(97, fps=24.0)
    m30 = resample(m24, 30.0)
    assert m30.num_frames == 121 and m30.fps == 30.0
    np.testing.assert_allclose(m30.joints()[::5], m24.joints()[::4], atol=1e-9)
    assert resample(m30, 30.0) is m30


def test_normalization_round_trip(tmp_path):
    x = torch.randn(4, 10, 336, generator=torch.Generator().manual_seed(0))
    x[..., 5] = 2.0  # a constant channel
    stats = NormalizationStats.from_states(x)
    stats.save(tmp_path / "stats.npz")
    loaded = NormalizationStats.load(tmp_path / "stats.npz")
    y = loaded.normalize(x)
    assert torch.isfinite(y).all()
    torch.testing.assert_close(loaded.denormalize(y), x, atol=1e-5, rtol=1e-5)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(MotionFormatError):
        NormalizationStats.load(tmp_path / "bad.npz")


def test_motion_file_round_trip(tmp_path):
    m = random_motion()
    path = tmp_path / "m.npz"
    save_motion_npz(path, m, scores=np.arange(3.0))
    with np.load(path) as data:
        assert data["joints"].dtype == np.float32 and data["joints"].shape == (40, 22, 3)
        assert data["rotations"].shape == (40, 22, 4) and float(data["fps"]) == 30.0
        assert list(data["joint_names"]) == list(JOINT_NAMES)
    back, extra = load_motion_npz(path)
    np.testing.assert_allclose(back.joints(), m.joints(), atol=1e-5)
    np.testing.assert_array_equal(extra["scores"], np.arange(3.0))


def test_motion_file_without_offsets(tmp_path):
    m = random_motion()
    np.savez(tmp_path / "m.npz", joints=m.joints(), rotations=m.rotations, root_translation=m.root_translation, fps=30.0)
    back, _ = load_motion_npz(tmp_path / "m.npz")
    np.testing.assert_allclose(back.joints(), m.joints(), atol=1e-9)


@pytest.mark.parametrize("content", [b"", b"garbage", None])
def test_bad_motion_files(tmp_path, content):
    path = tmp_path / "m.npz"
    if content is None:
        np.savez(path, joints=np.zeros((3, 22, 3)))
    else:
        path.write_bytes(content)
    with pytest.raises(MotionFormatError):
        load_motion_npz(path)


def test_motion_rejects_nan_and_bad_shapes():
    m = random_motion()
    bad = m.rotations.copy()
    bad[3, 4, 0] = np.nan
    with pytest.raises(MotionFormatError, match="NaN"):
        Motion(bad, m.root_translation, m.skeleton)
    with pytest.raises(MotionFormatError):
        Motion(m.rotations[:, :21], m.root_translation, m.skeleton)


def test_resampling_refuses_a_motion_that_would_not_fit_in_memory():
    from core.errors import MotionFormatError
    from core.motion.motion import Motion
    from core.motion.resample import resample
    from core.skeleton import Skeleton

    rot = np.zeros((3, 22, 4))
    rot[..., 0] = 1.0
    slow = Motion(rot, np.zeros((3, 3)), Skeleton.template(), fps=1e-9)  # a BVH "Frame Time: 1e9"
    with pytest.raises(MotionFormatError, match="Frame Time"):
        resample(slow, 30.0)


@pytest.mark.parametrize("change, message", [
    ({"joint_names": np.array("pelvis")}, "not on the 22-joint skeleton"),           # a 0-d array (fuzzing)
    ({"rotations": np.full((3, 22, 4), "x")}, "rotations must hold numbers"),
    ({"root_translation": np.zeros((2, 3))}, "root_translation must be (3, 3)"),
    ({"offsets": None, "joints": np.float64(1.0)}, "joints must be (frames, 22, 3)"),
    ({"offsets": None, "joints": np.full((3, 22, 3), "nonsense")}, "joints must hold numbers"),
], ids=["names-0d", "rotations-text", "root-rows", "joints-0d", "joints-text"])
def test_motion_files_the_fuzzer_broke_are_refused(tmp_path, change, message):
    """tools/fuzz_inputs.py found these raising TypeError/IndexError/ValueError."""
    m = random_motion(frames=3)
    save_motion_npz(tmp_path / "m.npz", m)
    d = dict(np.load(tmp_path / "m.npz"))
    d.update({k: v for k, v in change.items() if v is not None})
    for k in [k for k, v in change.items() if v is None]:
        del d[k]
    np.savez(tmp_path / "bad.npz", **d)
    with pytest.raises(MotionFormatError, match=re.escape(message)):
        load_motion_npz(tmp_path / "bad.npz")


def test_a_corrupt_npy_header_is_a_motion_format_error(tmp_path):
    import io
    import zipfile

    save_motion_npz(tmp_path / "m.npz", random_motion(frames=3))
    with zipfile.ZipFile(tmp_path / "m.npz") as z:
        members = {n: z.read(n) for n in z.namelist()}
    members["rotations.npy"] = members["rotations.npy"].replace(b"'shape': (", b"'shape': ((", 1)  # TokenError in numpy
    members["fps.npy"] = b"no npy magic"                                                         # read as bytes
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for n, b in members.items():
            z.writestr(n, b)
    (tmp_path / "bad.npz").write_bytes(buf.getvalue())
    with pytest.raises(MotionFormatError, match="cannot read motion file"):
        load_motion_npz(tmp_path / "bad.npz")


@pytest.mark.parametrize("shape, descr, message", [
    ((2**31, 22, 4), "<f4", r"claims \(2147483648, 22, 4\) float32 \(720,896 MiB\)"),
    ((22,), "<U-1", "damaged header"),
])
def test_an_array_header_that_asks_for_more_than_the_file_holds_is_refused_before_numpy_allocates(
        tmp_path, shape, descr, message, monkeypatch):
    """tools/fuzz_inputs.py: a damaged .npy header made numpy allocate 112 GiB (MemoryError)."""
    import io
    import zipfile

    from numpy.lib import format as npy

    save_motion_npz(tmp_path / "m.npz", random_motion(frames=3))
    with zipfile.ZipFile(tmp_path / "m.npz") as z:
        members = {n: z.read(n) for n in z.namelist()}
    head = io.BytesIO()
    npy.write_array_header_1_0(head, {"descr": descr, "fortran_order": False, "shape": shape})
    members["rotations.npy"] = head.getvalue() + b"\x00" * 64  # the magic, the header, a little data
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for n, b in members.items():
            z.writestr(n, b)
    (tmp_path / "bad.npz").write_bytes(buf.getvalue())
    monkeypatch.setattr(np.lib.format, "read_array", lambda *a, **k: pytest.fail("numpy was asked to read it"))
    with pytest.raises(MotionFormatError, match=message):
        load_motion_npz(tmp_path / "bad.npz")
