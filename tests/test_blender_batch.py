"""Headless batch runs: ``python -m nifty_blender.batch`` on a saved scene keys an Action
per target, saves the .blend and BVH files; errors give a message and a non-zero exit."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import pytest
from test_addon_helpers import REPO, add_chair, bpy, bpy_exit_guard, fresh_scene  # noqa: F401

SHARED_CMU = REPO.parent / "shared" / "mocap" / "cmu"
pytestmark = pytest.mark.skipif(not SHARED_CMU.is_dir(), reason="../shared/mocap/cmu is not present")


def _batch(*args, timeout=240):
    env = dict(os.environ, NIFTY_GENERATOR="mocap-standin", PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "nifty_blender.batch", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("batch") / "scene.blend"
    fresh_scene()
    bpy.ops.nifty.add_character()
    add_chair((0.0, 1.6, 0.0), math.pi)
    add_chair((1.5, 0.0, 0.0), math.pi / 2, kind="stool_low_round")
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    return path


def test_batch_keys_every_target_and_saves(scene_file, tmp_path):
    out, bvh = tmp_path / "result.blend", tmp_path / "out.bvh"
    r = _batch("--blend", str(scene_file), "--target", "Chair,Stool Low Round", "--armature", "NIFTY Character",
               "--action", "sit", "--samples", "2", "--seed", "0", "--front", "POS_Y",
               "--out", str(out), "--bvh", str(bvh))
    assert r.returncode == 0, r.stderr[-3000:]
    assert "keyed 'NIFTY Sit Chair'" in r.stdout and "keyed 'NIFTY Sit Stool Low Round'" in r.stdout
    assert out.is_file()
    assert (tmp_path / "out_Chair.bvh").is_file() and (tmp_path / "out_Stool_Low_Round.bvh").is_file()
    from core.io.bvh import read_bvh

    parsed = read_bvh(tmp_path / "out_Chair.bvh")
    assert len(parsed.joints) >= 22 and parsed.values.shape[0] > 30
    bpy.ops.wm.open_mainfile(filepath=str(out))
    assert {"NIFTY Sit Chair", "NIFTY Sit Stool Low Round"} <= set(bpy.data.actions.keys())


def test_batch_errors_exit_non_zero_with_a_message(scene_file):
    r = _batch("--blend", str(scene_file), "--target", "Sofa", "--action", "sit")
    assert r.returncode == 1 and "no object named 'Sofa'" in r.stderr
    r = _batch("--blend", str(scene_file), "--target", "NIFTY Character", "--action", "sit")
    assert r.returncode == 1 and "not a mesh" in r.stderr
    r = _batch("--blend", str(scene_file) + ".missing", "--target", "Chair")
    assert r.returncode == 1 and "no such .blend" in r.stderr
    r = _batch("--target", "Chair", "--action", "dance")
    assert r.returncode == 2 and "invalid choice" in r.stderr


def test_batch_help():
    r = _batch("--help", timeout=60)
    assert r.returncode == 0 and "--target" in r.stdout and "--bvh" in r.stdout


def test_batch_script_run_the_way_blender_p_runs_it(scene_file, tmp_path):
    """``blender -b scene.blend -P <extension>/batch.py -- ...``: Blender opens the file,
    then executes batch.py as ``__main__`` (no package) with its own arguments before
    ``--``. The same with the bpy module: open the file, set that argv, run the path."""
    out = tmp_path / "p_result.blend"
    script = REPO / "nifty_blender" / "batch.py"
    code = (
        "import runpy, sys, bpy\n"
        f"bpy.ops.wm.open_mainfile(filepath={str(scene_file)!r})\n"
        f"sys.argv = ['blender', '-b', {str(scene_file)!r}, '-P', {str(script)!r}, '--', '--target', 'Chair',"
        f" '--armature', 'NIFTY Character', '--samples', '2', '--front', 'POS_Y', '--out', {str(out)!r}]\n"
        f"runpy.run_path({str(script)!r}, run_name='__main__')\n"
    )
    env = dict(os.environ, NIFTY_GENERATOR="mocap-standin")
    env.pop("PYTHONPATH", None)  # the script must find its add-on from its own folder
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "keyed 'NIFTY Sit Chair'" in r.stdout and out.is_file()
