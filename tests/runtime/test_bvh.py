"""BVH reader/writer: round trips, FK golden values, malformed input, Blender read-back."""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import pytest

import core.io.bvh as bvh_module
from core.errors import BVHError
from core.io.bvh import BVHMotion, bvh_from_rotations, parse_bvh, read_bvh, write_bvh
from core.rotations import matrix_from_euler

# A small file with unusual channels: root with rotations before positions and a non-zero
# OFFSET, XYZ / YZX orders, a joint without channels, a non-root joint with positions,
# one with only two position channels, End Sites.
UNUSUAL = """HIERARCHY
ROOT Hips
{
\tOFFSET 5 7 -3
\tCHANNELS 6 Zrotation Xrotation Yrotation Xposition Yposition Zposition
\tJOINT Spine
\t{
\t\tOFFSET 0 10 1
\t\tCHANNELS 3 Xrotation Yrotation Zrotation
\t\tJOINT Fixed
\t\t{
\t\t\tOFFSET 2 8 0
\t\t\tCHANNELS 0
\t\t\tJOINT Head
\t\t\t{
\t\t\t\tOFFSET 0 5 1
\t\t\t\tCHANNELS 3 Yrotation Zrotation Xrotation
\t\t\t\tEnd Site
\t\t\t\t{
\t\t\t\t\tOFFSET 0 4 0
\t\t\t\t}
\t\t\t}
\t\t}
\t}
\tJOINT Leg
\t{
\t\tOFFSET 3 -10 0
\t\tCHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
\t\tJOINT Foot
\t\t{
\t\t\tOFFSET 0 -9 2
\t\t\tCHANNELS 5 Zposition Xposition Xrotation Zrotation Yrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 -1 3
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 0
Frame Time: 0.0333333
"""

# Hand-written, with answers worked out on paper (see test_forward_kinematics_golden).
GOLDEN = """HIERARCHY
ROOT root
{
  OFFSET 10 10 10
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT a
  {
    OFFSET 0 1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
  JOINT b
  {
    OFFSET 1 0 0
    CHANNELS 2 Xrotation Zrotation
    End Site
    {
      OFFSET 1 0 0
    }
  }
  JOINT still
  {
    OFFSET 0 0 -2
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 0 0 0 0 0   0 0 0   0 0
1 2 3 90 0 0  0 90 0  90 90
"""


def _with_values(motion: BVHMotion, values: np.ndarray, frame_time: float = 1 / 30) -> BVHMotion:
    return BVHMotion(joints=motion.joints, frame_time=frame_time, values=values)


def _random_unusual(frames=6, seed=0) -> BVHMotion:
    base = parse_bvh(UNUSUAL)
    rng = np.random.default_rng(seed)
    return _with_values(base, rng.uniform(-70, 70, (frames, base.values.shape[1])))


def _assert_same(a: BVHMotion, b: BVHMotion, atol=1e-4):
    assert a.names == b.names
    assert [j.parent for j in a.joints] == [j.parent for j in b.joints]
    assert [j.channels for j in a.joints] == [j.channels for j in b.joints]
    assert [j.is_end_site for j in a.joints] == [j.is_end_site for j in b.joints]
    np.testing.assert_allclose([j.offset for j in a.joints], [j.offset for j in b.joints], atol=atol)
    assert a.values.shape == b.values.shape
    np.testing.assert_allclose(a.values, b.values, atol=atol)
    assert a.frame_time == pytest.approx(b.frame_time, rel=1e-9)


# ----------------------------------------------------------------------------- reading


def test_cmu_clip_round_trip(cmu_dir, tmp_path):
    motion = read_bvh(cmu_dir / "sit" / "13_01.bvh")
    assert motion.values.shape == (462, 66)
    assert motion.fps == pytest.approx(24.0, rel=1e-6)
    assert motion.names[:3] == ("hip", "abdomen", "chest")
    assert motion.joints[0].channels == ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    assert "head_end" in motion.names and motion.joints[motion.joint_index("head_end")].is_end_site
    write_bvh(tmp_path / "out.bvh", motion)
    again = read_bvh(tmp_path / "out.bvh")
    _assert_same(motion, again)
    np.testing.assert_allclose(again.forward_kinematics()[0], motion.forward_kinematics()[0], atol=1e-3)


def test_synthetic_round_trip(tmp_path):
    motion = _random_unusual()
    assert motion.names == ("Hips", "Spine", "Fixed", "Head", "Head_end", "Leg", "Foot", "Foot_end")
    assert [motion.channel_offset(j) for j in range(len(motion.joints))] == [0, 6, 9, 9, 12, 12, 18, 23]
    write_bvh(tmp_path / "u.bvh", motion)
    _assert_same(motion, read_bvh(tmp_path / "u.bvh"))


def test_three_channel_root_round_trip(tmp_path):
    text = UNUSUAL.replace("CHANNELS 6 Zrotation Xrotation Yrotation Xposition Yposition Zposition",
                           "CHANNELS 3 Yrotation Xrotation Zrotation")
    base = parse_bvh(text)
    assert base.joints[0].channels == ("Yrotation", "Xrotation", "Zrotation")
    motion = _with_values(base, np.random.default_rng(1).uniform(-90, 90, (4, base.values.shape[1])))
    # A root without position channels sits at its OFFSET.
    np.testing.assert_allclose(motion.forward_kinematics()[0][:, 0], np.tile([5, 7, -3], (4, 1)))
    write_bvh(tmp_path / "r3.bvh", motion)
    _assert_same(motion, read_bvh(tmp_path / "r3.bvh"))


def test_messy_whitespace_and_number_formats():
    lines = GOLDEN.splitlines()
    messy = "\r\n".join(lines).replace("  ", " \t  ")
    messy = messy.replace("Frames: 2", "Frames:2").replace("Frame Time: 0.5", "Frame   Time :\t5.0E-1")
    messy = messy.replace("1 2 3 90 0 0  0 90 0  90 90", "1e0 2.0\r\n +3 9e1 0\r\n0 0 .9E2 -0.0 9.0e+01   90")
    expected = parse_bvh(GOLDEN)
    got = parse_bvh(messy)
    _assert_same(expected, got, atol=0)
    # The same as UTF-8 bytes with a BOM, and with old-Mac line ends.
    _assert_same(expected, parse_bvh(b"\xef\xbb\xbf" + messy.encode()), atol=0)
    _assert_same(expected, parse_bvh(messy.replace("\r\n", "\r")), atol=0)


def test_names_keywords_and_duplicates():
    text = GOLDEN.replace("JOINT a", "JOINT left arm").replace("JOINT b", "joint root")
    text = text.replace("JOINT still", "JOINT root").replace("End Site", "End site", 1)
    text = text.replace("CHANNELS 2 Xrotation Zrotation", "channels 2 xrotation ZROTATION")
    motion = parse_bvh(text)
    # Words joined with '_', duplicates made unique as Blender's importer does.
    assert motion.names == ("root", "left_arm", "left_arm_end", "root.001", "root.001_end", "root.002")
    assert motion.joints[3].channels == ("Xrotation", "Zrotation")


def test_small_chunks_give_the_same_result(monkeypatch, cmu_dir):
    """The chunked tokenizer must not care where chunk boundaries fall (even inside \\r\\n)."""
    text = "\r\n".join(GOLDEN.splitlines()) + "\r\n"
    expected = parse_bvh(text)
    bad = text.replace("0 90 0  90 90", "0 90 0  9x0 90")
    with pytest.raises(BVHError) as ref:
        parse_bvh(bad)
    clip = (cmu_dir / "sit" / "13_01.bvh").read_text()
    clip_expected = parse_bvh(clip, max_frames=20)
    for chunk in (1, 2, 3, 7, 64):
        monkeypatch.setattr(bvh_module, "_CHUNK", chunk)
        _assert_same(expected, parse_bvh(text), atol=0)
        with pytest.raises(BVHError) as err:
            parse_bvh(bad)
        assert (err.value.line, err.value.frame) == (ref.value.line, ref.value.frame) == (33, 1)
    monkeypatch.setattr(bvh_module, "_CHUNK", 4096)
    _assert_same(clip_expected, parse_bvh(clip, max_frames=20), atol=0)


def test_long_lines_are_cut_at_spaces(monkeypatch):
    """A file whose MOTION numbers are all on one line is read in bounded pieces."""
    monkeypatch.setattr(bvh_module, "_CHUNK", 16)
    one_line = GOLDEN.replace("0 0 0   0 0\n1 2 3", "0 0 0   0 0 1 2 3")
    _assert_same(parse_bvh(GOLDEN), parse_bvh(one_line), atol=0)


def test_max_frames_reads_only_the_start():
    text = GOLDEN.replace("Frames: 2", "Frames: 3") + "this is not checked\n"
    assert parse_bvh(text, max_frames=2).values.shape == (2, 11)
    assert parse_bvh(text, max_frames=0).values.shape == (0, 11)
    assert parse_bvh(GOLDEN, max_frames=50).values.shape == (2, 11)
    with pytest.raises(BVHError, match="not a number"):
        parse_bvh(text, max_frames=3)


def test_skeleton_only_file():
    motion = parse_bvh(GOLDEN[: GOLDEN.index("Frames:")] + "Frames: 0\nFrame Time: 0.04\n")
    assert motion.values.shape == (0, 11)
    positions, rotations = motion.forward_kinematics()
    assert positions.shape == (0, 6, 3) and rotations.shape == (0, 6, 3, 3)


def test_values_are_read_only():
    motion = parse_bvh(GOLDEN)
    with pytest.raises(ValueError):
        motion.values[0, 0] = 1.0


def test_read_biggest_cmu_clip_is_fast(cmu_dir):
    biggest = max(cmu_dir.rglob("*.bvh"), key=lambda p: p.stat().st_size)
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        motion = read_bvh(biggest)
        best = min(best, time.perf_counter() - start)
    assert motion.values.shape[0] > 1000
    assert best < 0.5, f"reading {biggest.name} took {best:.3f} s"


# ----------------------------------------------------------------------------- kinematics


def test_forward_kinematics_golden():
    motion = parse_bvh(GOLDEN)
    names = motion.names
    assert names == ("root", "a", "a_end", "b", "b_end", "still")
    positions, rotations = motion.forward_kinematics()
    # Frame 0: every angle 0; position channels replace the root OFFSET (10, 10, 10).
    np.testing.assert_allclose(
        positions[0], [[0, 0, 0], [0, 1, 0], [0, 2, 0], [1, 0, 0], [2, 0, 0], [0, 0, -2]], atol=1e-12
    )
    # Frame 1: root at (1, 2, 3) turned 90 deg about Z; a: Rx 90; b: Rx 90 then Rz 90 (intrinsic).
    #   a   = (1,2,3) + Rz90 (0,1,0) = (0,2,3);  a_end = a + Rz90 Rx90 (0,1,0) = a + (0,0,1)
    #   b   = (1,2,3) + Rz90 (1,0,0) = (1,3,3);  b_end = b + Rz90 Rx90 Rz90 (1,0,0) = b + (0,0,1)
    #   still = (1,2,3) + Rz90 (0,0,-2)
    np.testing.assert_allclose(
        positions[1], [[1, 2, 3], [0, 2, 3], [0, 2, 4], [1, 3, 3], [1, 3, 4], [1, 2, 1]], atol=1e-12
    )
    rz90 = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], dtype=float)
    rx90 = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float)
    np.testing.assert_allclose(rotations[1, 0], rz90, atol=1e-12)
    np.testing.assert_allclose(rotations[1, 1], rz90 @ rx90, atol=1e-12)
    np.testing.assert_allclose(rotations[1, 4], rz90 @ rx90 @ rz90, atol=1e-12)  # End Site: parent's
    np.testing.assert_allclose(motion.local_rotations()[:, 5], np.broadcast_to(np.eye(3), (2, 3, 3)))
    local_t = motion.local_translations()
    np.testing.assert_allclose(local_t[1, 0], [1, 2, 3])
    np.testing.assert_allclose(local_t[1, 5], [0, 0, -2])


def test_partial_position_channels_use_zero_for_missing_axes():
    motion = _random_unusual(frames=3)
    foot = motion.joint_index("Foot")
    col = motion.channel_offset(foot)
    local_t = motion.local_translations()[:, foot]
    # Channels "Zposition Xposition": x from the second, y = 0 (not the OFFSET's -9), z from the first.
    x, z = motion.values[:, col + 1], motion.values[:, col]
    np.testing.assert_allclose(local_t, np.stack([x, np.zeros_like(x), z], -1))


def test_bvh_from_rotations_round_trip(tmp_path):
    # A breadth-first joint order (like SMPL's), which the BVH must re-order depth-first.
    names = ["pelvis", "l_hip", "r_hip", "spine", "l_knee", "r_knee", "head"]
    parents = [-1, 0, 0, 0, 1, 2, 3]
    rng = np.random.default_rng(3)
    offsets = rng.normal(size=(7, 3)) * 10
    frames = 8
    rot = matrix_from_euler(rng.uniform(-3, 3, (frames, 7, 3)), "XYZ")
    root = rng.normal(size=(frames, 3)) * 50
    ends = {4: np.array([0.0, -5, 1]), 5: np.array([0.0, -5, 1]), 6: np.array([0.0, 3, 0])}
    motion = bvh_from_rotations(names, parents, offsets, rot, root, 1 / 30, rotation_order="ZXY", end_sites=ends)
    assert motion.names == (
        "pelvis", "l_hip", "l_knee", "l_knee_end", "r_hip", "r_knee", "r_knee_end", "spine", "head", "head_end"
    )
    assert motion.joints[0].channels == ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    assert motion.joints[1].channels == ("Zrotation", "Xrotation", "Yrotation")

    # Independent FK from the inputs.
    world_r = np.zeros((frames, 7, 3, 3))
    world_p = np.zeros((frames, 7, 3))
    for j, p in enumerate(parents):
        if p < 0:
            world_r[:, j], world_p[:, j] = rot[:, j], root
        else:
            world_r[:, j] = world_r[:, p] @ rot[:, j]
            world_p[:, j] = world_p[:, p] + np.einsum("fab,b->fa", world_r[:, p], offsets[j])
    write_bvh(tmp_path / "b.bvh", motion, precision=8)
    again = read_bvh(tmp_path / "b.bvh")
    positions, rotations = again.forward_kinematics()
    for j, name in enumerate(names):
        k = again.joint_index(name)
        np.testing.assert_allclose(positions[:, k], world_p[:, j], atol=1e-5)
        np.testing.assert_allclose(rotations[:, k], world_r[:, j], atol=1e-6)
    head_end = positions[:, again.joint_index("head_end")]
    np.testing.assert_allclose(head_end, world_p[:, 6] + np.einsum("fab,b->fa", world_r[:, 6], ends[6]), atol=1e-5)
    # Unwrapped Euler angles: no 360-degree jumps between frames.
    assert np.abs(np.diff(motion.values[:, 3:], axis=0)).max() < 360


def test_writer_refuses_unwritable_motions(tmp_path):
    motion = _random_unusual(frames=2)
    bad = motion.values.copy()
    bad[1, 4] = np.nan
    with pytest.raises(BVHError, match="non-finite"):
        write_bvh(tmp_path / "x.bvh", _with_values(motion, bad))
    with pytest.raises(BVHError, match="cannot write"):
        write_bvh(tmp_path / "missing_dir" / "x.bvh", motion)
    spaced = bvh_from_rotations(["my root"], [-1], np.zeros((1, 3)), np.eye(3)[None, None], np.zeros((1, 3)), 0.1)
    with pytest.raises(BVHError, match="spaces"):
        write_bvh(tmp_path / "y.bvh", spaced)


# ----------------------------------------------------------------------------- bad input


def _deep(levels: int) -> str:
    return "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n" + "JOINT j\n{\nOFFSET 0 0 0\n" * levels


MALFORMED = {
    "empty file": ("", "empty file", None, None),
    "only whitespace": (" \r\n\t\n", "empty file", None, None),
    "not bvh": ("hello world\n", "not a BVH file", 1, None),
    "binary garbage": (b"HIERARCHY\nROOT \xff\xfe\x00\x81garbage", "not a text file", 2, None),
    "truncated hierarchy": (GOLDEN[: GOLDEN.index("JOINT b")], "truncated hierarchy", 15, None),
    "missing brace": (GOLDEN.replace("JOINT a\n  {", "JOINT a"), "expected '{' after JOINT a", 7, None),
    "extra closing brace": (GOLDEN.replace("  }\n  JOINT b", "  }\n  }\n  }\n  JOINT b"), "unmatched '}' after the hierarchy", 16, None),
    "missing MOTION": (GOLDEN[: GOLDEN.index("MOTION")], "missing MOTION", 29, None),
    "unknown channel": (GOLDEN.replace("2 Xrotation Zrotation", "2 Xrotation Wrotation"), "unknown channel 'Wrotation'", 18, None),
    "channel count too big": (GOLDEN.replace("2 Xrotation Zrotation", "3 Xrotation Zrotation"), "lists only 2 channel names", 18, None),
    "channel count too small": (GOLDEN.replace("2 Xrotation Zrotation", "1 Xrotation Zrotation"), "lists more than 1", 18, None),
    "more than 6 channels": (GOLDEN.replace("2 Xrotation Zrotation", "7 Xrotation Zrotation"), "more than 6", 18, None),
    "duplicate channel": (GOLDEN.replace("2 Xrotation Zrotation", "2 Xrotation Xrotation"), "listed twice", 18, None),
    "missing OFFSET": (GOLDEN.replace("OFFSET 0 0 -2\n", ""), "joint 'still' has no OFFSET", 26, None),
    "bad OFFSET": (GOLDEN.replace("OFFSET 0 0 -2", "OFFSET 0 -2"), "OFFSET needs 3 numbers, found '}'", 27, None),
    "too few numbers in a frame": (GOLDEN.replace("90 0  90 90", "90 0  90"), "too few numbers in a frame", 33, 1),
    "too many numbers in a frame": (GOLDEN.replace("90 0  90 90", "90 0  90 90 1"), "too many numbers in a frame", 33, 1),
    "frame count too big": (GOLDEN.replace("Frames: 2", "Frames: 5"), "frame count mismatch", 33, 2),
    "frame count too small": (GOLDEN.replace("Frames: 2", "Frames: 1"), "frame count mismatch", 33, 1),
    "huge frame count": (GOLDEN.replace("Frames: 2", "Frames: 99999999"), "too few numbers", 33, 2),
    "absurd frame count": (GOLDEN.replace("Frames: 2", "Frames: 1" + "0" * 30), "more than 100000000", 30, None),
    "negative frame count": (GOLDEN.replace("Frames: 2", "Frames: -2"), "whole number", 30, None),
    "missing Frames": (GOLDEN.replace("Frames: 2\n", ""), "expected 'Frames:", 30, None),
    "zero frame time": (GOLDEN.replace("Frame Time: 0.5", "Frame Time: 0"), "frame time must be positive", 31, None),
    "negative frame time": (GOLDEN.replace("Frame Time: 0.5", "Frame Time: -0.04"), "frame time must be positive", 31, None),
    "missing frame time": (GOLDEN[: GOLDEN.index("Frame Time")], "missing 'Frame Time:", 31, None),
    "NaN value": (GOLDEN.replace("90 0  90 90", "90 0  nan 90"), "'nan' is not a finite number (channel b Xrotation)", 33, 1),
    "inf value": (GOLDEN.replace("1 2 3 90", "1 2 3 inf"), "not a finite number (channel root Zrotation)", 33, 1),
    "overflowing value": (GOLDEN.replace("1 2 3 90", "1 2 1e999 90"), "'1e999' is not a finite number", 33, 1),
    "word in data": (GOLDEN.replace("1 2 3 90", "1 2 x3 90"), "not a number in the MOTION data: 'x3'", 33, 1),
    "10,000-deep nesting": (_deep(10_000), "nested deeper than 1000", 3002, None),
    "1,001-deep nesting": (_deep(1_001), "nested deeper than 1000", 3002, None),
    "End Site with children": (GOLDEN.replace("OFFSET 0 1 0\n    }", "OFFSET 0 1 0\n JOINT x {"), "End Site cannot have children", 13, None),
    "JOINT without a name": (GOLDEN.replace("JOINT b", "JOINT"), "JOINT without a name", 15, None),
    "word too long": (GOLDEN.replace("JOINT b", "JOINT " + "b" * 10_000), "longer than 4096", 15, None),
    "MOTION inside a joint": (GOLDEN.replace("  JOINT still", "MOTION"), "MOTION inside joint 'root'", 24, None),
    "End without Site": (GOLDEN.replace("End Site\n    {\n      OFFSET 1 0 0", "End\n    {\n      OFFSET 1 0 0"), "expected 'End Site'", 19, None),
    "CHANNELS after a child": (GOLDEN.replace("OFFSET 0 0 -2\n", "OFFSET 0 0 -2\n JOINT c { OFFSET 0 0 0 }\n CHANNELS 0\n"), "must come before its child joints", 28, None),
    "no ROOT": ("HIERARCHY\nMOTION\nFrames: 0\nFrame Time: 1\n", "no ROOT joint", 2, None),
}


@pytest.mark.parametrize("name", list(MALFORMED))
def test_malformed_input_raises_bvh_error(name):
    text, message, line, frame = MALFORMED[name]
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(BVHError) as err:
            parse_bvh(text)
        elapsed = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert message in str(err.value)
    assert err.value.line == line and err.value.frame == frame, str(err.value)
    assert elapsed < 5.0 and peak < 300 * 2**20


def _flat(joints: int) -> str:
    return (
        "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n" + "JOINT j\n{\nOFFSET 0 0 0\n}\n" * (joints - 1)
        + "}\nMOTION\nFrames: 1\nFrame Time: 1\n\n"
    )


def test_joint_limit():
    start = time.perf_counter()
    motion = parse_bvh(_flat(10_000))  # exactly the limit (time measured without tracemalloc)
    assert len(motion.joints) == 10_000 and motion.names[2] == "j.001"
    assert time.perf_counter() - start < 5.0
    with pytest.raises(BVHError, match="more than 10000 joints") as err:
        parse_bvh(_flat(10_001))
    assert err.value.line == 40001


def test_line_counts_match_str_split():
    """The vectorised per-line word count agrees with str.split() for any whitespace."""
    assert sorted(bvh_module._SPACE_CODES.tolist()) == [c for c in range(0x110000) if chr(c).isspace()]
    rng = np.random.default_rng(5)
    alphabet = list("0123456789.-e \t\n\x0b\x0c\x1c\x85\xa0\u2003\u3000x\u00e9\ud800")
    for _ in range(200):
        text = "".join(rng.choice(alphabet, size=int(rng.integers(0, 60))))
        expected = [len(line.split()) for line in text.split("\n")]
        assert bvh_module._line_counts(text).tolist() == expected, repr(text)
        for sample in (text, text.replace("\n", " ") * 3):  # short lines, then one long line
            words, counts = bvh_module._split_lines(sample)
            assert words == sample.split()
            assert counts.tolist() == [len(line.split()) for line in sample.split("\n")]


def test_bom_in_text_input():
    _assert_same(parse_bvh(GOLDEN), parse_bvh("\ufeff" + GOLDEN), atol=0)


def test_joint_without_channels_is_allowed():
    motion = parse_bvh(GOLDEN)
    still = motion.joints[motion.joint_index("still")]
    assert still.channels == () and not still.is_end_site


def test_read_bvh_file_errors(tmp_path):
    with pytest.raises(BVHError, match="cannot read"):
        read_bvh(tmp_path / "nope.bvh")
    with pytest.raises(BVHError, match="cannot read"):
        read_bvh(tmp_path)
    big = tmp_path / "big.bvh"
    with open(big, "wb") as f:  # sparse: takes no disk space, and must not be read
        f.truncate(2 * 1024**3 + 1)
    start = time.perf_counter()
    with pytest.raises(BVHError, match="over 2 GiB"):
        read_bvh(big)
    assert time.perf_counter() - start < 1.0
    bad = tmp_path / "bad.bvh"
    bad.write_bytes(GOLDEN.encode().replace(b"JOINT b", b"JOINT \xe9b"))
    with pytest.raises(BVHError, match="bad.bvh: not a text file") as err:
        read_bvh(bad)
    assert err.value.line == 15
    trunc = tmp_path / "trunc.bvh"
    trunc.write_text(GOLDEN[:-8])
    with pytest.raises(BVHError, match="trunc.bvh: too few numbers") as err:
        read_bvh(trunc)
    assert err.value.frame == 1


def test_parse_bvh_wants_text():
    with pytest.raises(TypeError):
        parse_bvh(12)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- Blender


# BVH (x, y, z) -> Blender (x, -z, y) for axis_forward='-Z', axis_up='Y'.
BLENDER_FROM_BVH = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float)


def _blender_import(path):
    bpy = pytest.importorskip("bpy")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.import_anim.bvh(
        filepath=str(path), target="ARMATURE", global_scale=1.0, axis_forward="-Z", axis_up="Y",
        rotate_mode="NATIVE", use_fps_scale=False, update_scene_fps=False, frame_start=1,
    )
    assert result == {"FINISHED"}
    (armature,) = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    return bpy, armature


def _check_against_blender(path, motion: BVHMotion, bones, frames, atol):
    bpy, armature = _blender_import(path)
    positions = motion.forward_kinematics()[0] @ BLENDER_FROM_BVH.T
    for f in frames:
        bpy.context.scene.frame_set(f + 1)  # frame_start=1 holds the file's frame 0
        for name in bones:
            bone = armature.pose.bones[name]
            head = np.array(armature.matrix_world @ bone.head)
            np.testing.assert_allclose(head, positions[f, motion.joint_index(name)], atol=atol, err_msg=f"{name} frame {f}")
    return bpy, armature, positions


def test_blender_reads_back_unusual_channels(tmp_path):
    motion = _random_unusual(frames=5, seed=7)
    path = tmp_path / "unusual.bvh"
    write_bvh(path, motion)
    bones = ["Hips", "Spine", "Fixed", "Head", "Leg", "Foot"]
    bpy, armature, positions = _check_against_blender(path, motion, bones, range(5), atol=1e-4)
    assert set(armature.pose.bones.keys()) == set(bones)
    # A bone ending in an End Site has its tail there.
    bpy.context.scene.frame_set(3)
    tail = np.array(armature.matrix_world @ armature.pose.bones["Head"].tail)
    np.testing.assert_allclose(tail, positions[2, motion.joint_index("Head_end")], atol=1e-4)


def test_blender_reads_back_cmu_clip(cmu_dir, tmp_path):
    motion = read_bvh(cmu_dir / "sit" / "13_01.bvh", max_frames=60)
    path = tmp_path / "13_01_short.bvh"
    write_bvh(path, motion)
    _check_against_blender(path, motion, ["hip", "lShin", "rHand", "head"], [0, 17, 59], atol=1e-3)


def test_blender_names_duplicates_like_we_do(tmp_path):
    # (Blender's importer cannot read joints with 1 or 2 rotation channels, so not GOLDEN.)
    text = UNUSUAL
    for name in ("Head", "Leg", "Foot"):
        text = text.replace(f"JOINT {name}", "JOINT Spine")
    text = text.replace("Frames: 0", "Frames: 1") + " ".join(["1.5"] * 23) + "\n"  # (Blender fails on 0 frames)
    path = tmp_path / "dups.bvh"
    path.write_text(text)
    motion = parse_bvh(text)
    assert motion.names == ("Hips", "Spine", "Fixed", "Spine.001", "Spine.001_end", "Spine.002", "Spine.003", "Spine.003_end")
    _, armature = _blender_import(path)
    assert set(armature.pose.bones.keys()) == {j.name for j in motion.joints if not j.is_end_site}
