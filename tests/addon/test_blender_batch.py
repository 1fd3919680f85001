"""Headless batch runs: ``python -m nifty_blender.batch`` on a saved scene keys an Action
per target, saves the .blend and BVH files; errors give a message and a non-zero exit.

Runs that generate use the TEST STAND-IN generator (tests/addon/addon_standin.py), passed to
``nifty_blender.batch.main(argv, generator=...)`` by a small launcher in a subprocess
(the product has no switch for it)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_addon_helpers import REPO, add_chair, bpy, bpy_exit_guard, fresh_scene  # noqa: F401

SHARED_CMU = REPO.parent / "shared" / "mocap" / "cmu"
pytestmark = pytest.mark.skipif(not SHARED_CMU.is_dir(), reason="../shared/mocap/cmu is not present")


TESTS = Path(__file__).resolve().parent
# ``python -m nifty_blender.batch ARGS`` with the stand-in generator injected.
_STANDIN_LAUNCHER = (
    "import os, sys\n"
    f"sys.path.insert(0, {str(TESTS)!r})\n"
    "import addon_standin\n"
    "from nifty_blender import batch\n"
    "code = batch.main(['batch', *sys.argv[1:]], generator=addon_standin.standin_steps)\n"
    "sys.stdout.flush(); sys.stderr.flush(); os._exit(code)\n"
)


def _batch(*args, timeout=240, standin=True):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    command = ["-c", _STANDIN_LAUNCHER] if standin else ["-m", "nifty_blender.batch"]
    return subprocess.run([sys.executable, *command, *args], cwd=REPO, env=env,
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
    # core's one BVH writer: metres (the pelvis about 1 m up, not 100), End Sites on the leaves
    assert sum(j.is_end_site for j in parsed.joints) == 5
    assert 0.5 < parsed.values[0, 1] < 1.5
    bpy.ops.wm.open_mainfile(filepath=str(out))
    assert {"NIFTY Sit Chair", "NIFTY Sit Stool Low Round"} <= set(bpy.data.actions.keys())


def test_batch_errors_exit_non_zero_with_a_message(scene_file):
    # The product's own entry point: these fail before any generation.
    r = _batch("--blend", str(scene_file), "--target", "Sofa", "--action", "sit", standin=False)
    assert r.returncode == 1 and "no object named 'Sofa'" in r.stderr
    r = _batch("--blend", str(scene_file), "--target", "NIFTY Character", "--action", "sit", standin=False)
    assert r.returncode == 1 and "not a mesh" in r.stderr
    r = _batch("--blend", str(scene_file) + ".missing", "--target", "Chair", standin=False)
    assert r.returncode == 1 and "no such .blend" in r.stderr
    r = _batch("--target", "Chair", "--action", "dance", standin=False)
    assert r.returncode == 2 and "invalid choice" in r.stderr


def test_batch_help():
    r = _batch("--help", timeout=60, standin=False)
    assert r.returncode == 0 and "--target" in r.stdout and "--bvh" in r.stdout


def test_batch_script_run_the_way_blender_p_runs_it(scene_file, tmp_path):
    """``blender -b scene.blend -P <extension>/batch.py -- ...``: Blender opens the file,
    then executes batch.py as a plain file (no package) with its own arguments before
    ``--``. The same with the bpy module: open the file, set that argv, run the path (as
    a module of its own, not ``__main__``, so that its ``main`` can be given the stand-in
    generator; ``__main__`` only adds ``os._exit(main())``)."""
    out = tmp_path / "p_result.blend"
    script = REPO / "nifty_blender" / "batch.py"
    code = (
        "import os, runpy, sys, bpy\n"
        f"bpy.ops.wm.open_mainfile(filepath={str(scene_file)!r})\n"
        f"sys.argv = ['blender', '-b', {str(scene_file)!r}, '-P', {str(script)!r}, '--', '--target', 'Chair',"
        f" '--armature', 'NIFTY Character', '--samples', '2', '--front', 'POS_Y', '--out', {str(out)!r}]\n"
        f"batch = runpy.run_path({str(script)!r}, run_name='nifty_batch_script')\n"
        "assert 'nifty_blender' not in sys.modules  # not imported yet: batch.py must find it\n"
        f"sys.path.insert(0, {str(TESTS)!r})\n"
        "def standin(inputs):  # imports core only once batch.py has put the add-on's folder on the path\n"
        "    import addon_standin\n"
        "    return addon_standin.standin_steps(inputs)\n"
        "standin.generator_name = 'mocap-standin'\n"
        "code = batch['main'](generator=standin)\n"
        f"assert sys.modules['nifty_blender'].__file__ == {str(REPO / 'nifty_blender' / '__init__.py')!r}\n"
        "sys.stdout.flush(); os._exit(code)\n"
    )
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)  # the script must find its add-on from its own folder
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "keyed 'NIFTY Sit Chair'" in r.stdout and out.is_file()


BATCH_REFUSALS = [
    (["--samples", "100"], "--samples 100 is outside the allowed 1..32"),
    (["--samples", "0"], "--samples 0 is outside the allowed 1..32"),
    (["--seed", "-1"], "--seed -1 is outside the allowed"),
    (["--steps", "0"], "--steps 0 is outside the allowed 1..1000"),
    (["--guidance", "-1"], "--guidance -1 is outside the allowed"),
    (["--guidance", "nan"], "--guidance must be a finite number"),
    (["--cfg", "-50"], "--cfg -50 is outside the allowed"),
    (["--duration", "nan"], "--duration must be a finite number"),
    (["--duration", "20"], "--duration 20 is outside the allowed 3..8"),
    (["--duration", "1"], "--duration 1 is outside the allowed 3..8"),
    (["--bvh", "/nonexistent_folder_nifty/out.bvh"], "does not exist"),
    (["--out", "/nonexistent_folder_nifty/out.blend"], "does not exist"),
]


@pytest.mark.parametrize("extra, message", BATCH_REFUSALS, ids=[" ".join(e) for e, _ in BATCH_REFUSALS])
def test_batch_refuses_out_of_range_values_and_never_clamps(scene_file, tmp_path, extra, message):
    """A value the panel would clamp is refused with the allowed range (exit 2), before any
    generation, never a traceback or a crash of bpy's exit (exit 139 before)."""
    before = scene_file.read_bytes()
    r = _batch("--blend", str(scene_file), "--target", "Chair", "--action", "sit", *extra, standin=False)
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert message in r.stderr and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert scene_file.read_bytes() == before and list(tmp_path.iterdir()) == []
