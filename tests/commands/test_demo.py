"""The README's main job, end to end on the shipped weights."""

import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def test_demo_generates_sit_and_lift(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "core", "demo", "--out", str(tmp_path)],
        cwd=REPO, capture_output=True, text=True, timeout=900,
    )
    assert out.returncode == 0, out.stderr
    for name in ("sit_chair", "lift_box"):
        with np.load(tmp_path / f"{name}.npz") as data:
            assert data["joints"].shape == (150, 22, 3)
            assert np.isfinite(data["joints"]).all()
            assert data["scores"].shape == (10,)
        assert (tmp_path / f"{name}.bvh").stat().st_size > 1000
    assert (tmp_path / "demo.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


_BLEND_CHECK = (
    "import json, os, sys, bpy\n"
    "bpy.ops.wm.open_mainfile(filepath=sys.argv[1])\n"
    "out = {o.name: [o.animation_data.action.name, list(o.animation_data.action.frame_range)]\n"
    "       for o in bpy.data.objects if o.type == 'ARMATURE' and o.animation_data and o.animation_data.action}\n"
    "out['meshes'] = sorted(o.name for o in bpy.data.objects if o.type == 'MESH')\n"
    "import numpy as np\n"
    "low = {}\n"  # each character's lowest evaluated body vertex, every 5th frame
    "for rig in [o for o in bpy.data.objects if o.type == 'ARMATURE' and o.animation_data]:\n"
    "    body = [c for c in rig.children if c.type == 'MESH'][0]\n"
    "    f0, f1 = (int(x) for x in rig.animation_data.action.frame_range)\n"
    "    for f in range(f0, f1 + 1, 5):\n"
    "        bpy.context.scene.frame_set(f)\n"
    "        ev = body.evaluated_get(bpy.context.evaluated_depsgraph_get()); m = ev.to_mesh()\n"
    "        v = np.empty(len(m.vertices) * 3); m.vertices.foreach_get('co', v); ev.to_mesh_clear()\n"
    "        w = np.array(body.matrix_world); z = (v.reshape(-1, 3) @ w[:3, :3].T + w[:3, 3])[:, 2]\n"
    "        low[rig.name] = min(low.get(rig.name, 9.0), float(z.min()))\n"
    "out['lowest'] = low\n"
    "print(json.dumps(out)); sys.stdout.flush(); os._exit(0)\n"
)


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def test_blender_demo_scene_through_the_addon(tmp_path):
    """The main job's Blender half (tools/demo_blender.py, ~20 s): the demo scene built
    and generated through the add-on's operators with the shipped weights."""
    import importlib.util
    import json
    import os

    if importlib.util.find_spec("bpy") is None:
        import pytest

        pytest.skip("the bpy wheel is not installed")
    env = {k: v for k, v in os.environ.items() if k != "NIFTY_GENERATOR"}  # the product's generator
    out = subprocess.run([sys.executable, "tools/demo_blender.py", "--out", str(tmp_path)],
                         cwd=REPO, capture_output=True, text=True, timeout=600, env=env)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "[generator:" not in out.stdout  # the add-on names a generator other than the model
    for action in ("sit", "lift"):
        assert _png_size(tmp_path / f"blender_{action}.png") == (4 * 480, 270)
        if (tmp_path / f"blender_{action}_preview.png").exists():  # where the GPU module draws headless
            assert _png_size(tmp_path / f"blender_{action}_preview.png") == (960, 540)
    check = subprocess.run([sys.executable, "-c", _BLEND_CHECK, str(tmp_path / "demo_scene.blend")],
                           capture_output=True, text=True, timeout=300, env=env)
    assert check.returncode == 0, check.stderr[-2000:]
    scene = json.loads(check.stdout.strip().splitlines()[-1])
    assert scene["NIFTY Character"] == ["NIFTY Sit Chair", [1.0, 150.0]]
    assert scene["NIFTY Character.001"] == ["NIFTY Lift Box", [1.0, 150.0]]
    assert {"Chair", "Box", "Floor"} <= set(scene["meshes"])
    # the characters' feet on the floor (issue 15): no vertex of either body more than 1 cm under it
    assert set(scene["lowest"]) == {"NIFTY Character", "NIFTY Character.001"}
    assert all(low > -0.01 for low in scene["lowest"].values()), scene["lowest"]
