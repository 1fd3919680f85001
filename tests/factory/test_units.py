"""Units read from the skeleton's height (issue 17): a BVH in metres (or millimetres)
converts to the same motion as the centimetre original instead of a 1.5 cm character, a
motion .npz in centimetres is scaled to metres with a note, and a skeleton that is no
person in any unit is refused with its height."""

from __future__ import annotations

import numpy as np
import pytest

from core.cli import main as cli_main
from core.errors import MocapError, MotionFormatError
from core.factory.mocap.convert import convert_bvh_file
from core.io.bvh import BVHJoint, BVHMotion, read_bvh, write_bvh
from core.motion.motion import load_motion_npz, save_motion_npz
from core.motion.units import UnitsWarning, guess_metres_per_unit


def _scaled(bvh: BVHMotion, factor: float) -> BVHMotion:
    joints = tuple(BVHJoint(j.name, j.parent, j.offset * factor, j.channels, j.is_end_site) for j in bvh.joints)
    values = bvh.values.copy()
    col = 0
    for j in bvh.joints:
        for c in j.channels:
            if c.endswith("position"):
                values[:, col] *= factor
            col += 1
    return BVHMotion(joints, bvh.frame_time, values)


@pytest.fixture
def cm_clip(cmu_dir, tmp_path):
    source = cmu_dir / "sit" / "13_01.bvh"
    return read_bvh(source), convert_bvh_file(source, tmp_path / "cm.npz")


@pytest.mark.parametrize("factor, unit", [(0.01, "metres"), (10.0, "millimetres")])
def test_a_bvh_in_metres_or_millimetres_converts_to_the_same_motion(cm_clip, tmp_path, factor, unit):
    bvh, reference = cm_clip
    path = tmp_path / "sit" / "13_01.bvh"
    path.parent.mkdir()
    write_bvh(path, _scaled(bvh, factor), precision=9)
    clip = convert_bvh_file(path, tmp_path / "m.npz")
    assert clip.units == unit and reference.units == "centimetres"
    np.testing.assert_allclose(clip.motion.joints(), reference.motion.joints(), atol=2e-4)


def test_the_convert_command_says_which_unit_it_read(cm_clip, tmp_path, capsys):
    bvh, _ = cm_clip
    (tmp_path / "sit").mkdir()
    write_bvh(tmp_path / "sit" / "in_metres.bvh", _scaled(bvh, 0.01), precision=9)
    assert cli_main(["mocap", "--convert", str(tmp_path / "sit" / "in_metres.bvh"), "--out", str(tmp_path / "o.npz")]) == 0
    out = capsys.readouterr().out
    assert "read as metres (the skeleton stands 1.4" in out or "read as metres (the skeleton stands 1.5" in out, out


def test_a_bvh_whose_skeleton_is_no_person_is_refused_with_its_height(cm_clip, tmp_path):
    bvh, _ = cm_clip
    path = tmp_path / "sit" / "tiny.bvh"
    path.parent.mkdir()
    write_bvh(path, _scaled(bvh, 1e-4), precision=12)
    with pytest.raises(MocapError, match="units tall, which is no person"):
        convert_bvh_file(path, tmp_path / "t.npz")
    assert not (tmp_path / "t.npz").exists()


def test_a_motion_file_in_centimetres_is_read_in_metres_with_a_note(cm_clip, tmp_path, capsys):
    _, reference = cm_clip
    save_motion_npz(tmp_path / "m.npz", reference.motion)
    d = dict(np.load(tmp_path / "m.npz"))
    np.savez(tmp_path / "cm.npz", **{**d, "offsets": d["offsets"] * 100, "root_translation": d["root_translation"] * 100,
                                     "joints": d["joints"] * 100})
    with pytest.warns(UnitsWarning, match="a person in centimetres: read as centimetres"):
        motion, _ = load_motion_npz(tmp_path / "cm.npz")
    np.testing.assert_allclose(motion.joints(), reference.motion.joints(), atol=1e-5)
    with pytest.warns(UnitsWarning):  # without offsets: measured from the joints, the same
        motion, _ = load_motion_npz(_without(tmp_path, d, "offsets"))
    np.testing.assert_allclose(motion.joints(), reference.motion.joints(), atol=1e-4)
    d["offsets"] = d["offsets"] * 1e-3
    np.savez(tmp_path / "none.npz", **d)
    with pytest.raises(MotionFormatError, match="which is no person"):
        load_motion_npz(tmp_path / "none.npz")


def _without(tmp_path, d, key):
    path = tmp_path / f"no_{key}.npz"
    np.savez(path, **{k: (v * 100 if k in ("root_translation", "joints") else v) for k, v in d.items() if k != key})
    return path


def test_units_never_overlap():
    assert guess_metres_per_unit(1.45, "x") == (1.0, "metres")
    assert guess_metres_per_unit(152.8, "x") == (0.01, "centimetres")
    assert guess_metres_per_unit(1528.0, "x") == (0.001, "millimetres")
    for bad in (0.05, 5.0, 30.0, 400.0, 1e5, float("nan")):
        with pytest.raises(MotionFormatError):
            guess_metres_per_unit(bad, "x")


def test_the_metrics_command_prints_what_it_assumed(cm_clip, tmp_path, capsys):
    from core.commands.metrics import _load_motion

    _, reference = cm_clip
    save_motion_npz(tmp_path / "m.npz", reference.motion)
    d = dict(np.load(tmp_path / "m.npz"))
    np.savez(tmp_path / "cm.npz", **{**d, "offsets": d["offsets"] * 100, "root_translation": d["root_translation"] * 100})
    _load_motion(tmp_path / "cm.npz")
    assert "note: motion file" in capsys.readouterr().err
    _load_motion(tmp_path / "m.npz")
    assert capsys.readouterr().err == ""
