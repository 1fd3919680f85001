"""The main job's Blender half: the product at work, headless, before you open Blender.

    .venv/bin/python tools/demo_blender.py [--out out/demo] [--seed 0]

(``./nifty.sh demo`` runs it after ``python -m core demo``.) On an empty scene, through
the add-on's own operators and with its defaults (the shipped weights, 10 candidates,
10 sampler steps): Add NIFTY Character twice and two library objects (Add Library
Object: a chair and a box, their fronts, local +Y, turned towards the characters), then
Generate Sit for the first character on the chair and Generate Lift for the second one
on the box. Each result is a new Action on its character ("NIFTY Sit Chair" on
"NIFTY Character", "NIFTY Lift Box" on "NIFTY Character.001"), so pressing play in the
saved file plays both. Writes

    <out>/demo_scene.blend   the scene (both characters, the chair, the box, a floor,
                             a camera per action; the sit's camera is the scene camera)
    <out>/blender_sit.png    frames 1, 50, 100, 150 of the sit side by side (Workbench)
    <out>/blender_lift.png   the same for the lift
    <out>/blender_<action>_preview.png   the viewport preview of each generation (its
                             candidates' ghost skeletons and root paths, the chosen one
                             highlighted, the front arrow) drawn by the add-on's preview
                             code offscreen over frame 1 (skipped, with a note, where the
                             GPU module cannot draw headless)

and prints one line per step with its time. One scene in one process: a second factory
reset in the same bpy process hung (see tools/render_demo.py, whose scene set-up,
cameras and frame strips are reused here).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tools"))

# Where things stand: the characters at y = 0 facing +Y, each object 2.5 m in front of
# its character; the lift 4 m to the right of the sit so that neither is in the other's
# pictures (the other pair is also hidden from the render while one is drawn).
SIT_XY, LIFT_XY = (0.0, 0.0), (4.0, 0.0)
AHEAD_M = 2.5  # inside the 2.3-6.4 m approaches the default models were trained on


def _log(msg: str, t0: float) -> None:
    print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", flush=True)


def _hide_from_render(objs, hidden: bool) -> None:
    for o in objs:
        o.hide_render = hidden
        for child in o.children:
            child.hide_render = hidden


def build_and_generate(bpy, seed: int, t0: float):
    """The scene and both generations; returns {action: (character, object, seconds)}."""
    scene = bpy.context.scene
    s = scene.nifty
    made = {}
    for action, kind, xy, color in (("sit", "chair", SIT_XY, (0.55, 0.35, 0.2, 1)),
                                    ("lift", "box", LIFT_XY, (0.7, 0.6, 0.4, 1))):
        scene.cursor.location = (xy[0], xy[1], 0.0)
        if bpy.ops.nifty.add_character() != {"FINISHED"}:
            raise RuntimeError("Add NIFTY Character failed")
        character = bpy.context.active_object
        scene.cursor.location = (xy[0], xy[1] + AHEAD_M, 0.0)
        if bpy.ops.nifty.add_object(kind=kind, seed=seed) != {"FINISHED"}:
            raise RuntimeError(f"Add Library Object ({kind}) failed")
        obj = bpy.context.active_object
        obj.rotation_euler = (0.0, 0.0, math.pi)  # its front (local +Y) towards the character
        obj.color = color
        made[action] = (character, obj)
    scene.cursor.location = (0.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    _log(f"scene: '{made['sit'][0].name}' + '{made['sit'][1].name}', "
         f"'{made['lift'][0].name}' + '{made['lift'][1].name}'", t0)
    timings, previews = {}, {}
    for action, (character, obj) in made.items():
        # What a user does in the NIFTY panel: pick the target and the character, say
        # where the object's front is; everything else stays at its default.
        s.target, s.character, s.object_front = obj, character, "POS_Y"
        s.seed = seed
        start = time.perf_counter()
        op = bpy.ops.nifty.generate_sit if action == "sit" else bpy.ops.nifty.generate_lift
        result = op()
        timings[action] = time.perf_counter() - start
        if result != {"FINISHED"}:
            raise RuntimeError(f"Generate {action.capitalize()} returned {result}")
        from nifty_blender import preview

        previews[action] = preview.get()  # the candidates as the viewport preview shows them
        keyed = character.animation_data.action
        first, last = (int(f) for f in keyed.frame_range)
        _log(f"Generate {action.capitalize()}: '{keyed.name}' keyed on '{character.name}', frames {first}-{last}, "
             f"{s.candidates} candidates x {s.steps} steps in {timings[action]:.1f} s", t0)
    return {a: (c, o, timings[a]) for a, (c, o) in made.items()}, previews


def render_preview_picture(bpy, scene, data, png: Path, size) -> None:
    """The viewport preview of a generation (every candidate's ghost skeletons and root
    path, the chosen one highlighted, the object's front arrow), drawn by the add-on's
    own preview code into an offscreen buffer through the scene camera, over a Workbench
    frame (frame 1). Headless this works once a Workbench render has set up the GPU
    (EGL); ``bpy.ops.render.opengl`` does not (no OpenGL context in background mode)."""
    import tempfile

    import gpu
    import numpy as np
    from gpu_extras.batch import batch_for_shader

    from nifty_blender import preview, preview_lines
    from render_demo import _quiet, write_png

    w, h = size
    old = scene.render.resolution_x, scene.render.resolution_y
    scene.render.resolution_x, scene.render.resolution_y = w, h
    try:
        scene.frame_set(1)
        with tempfile.TemporaryDirectory() as tmp:
            scene.render.filepath = os.path.join(tmp, "frame.png")
            with _quiet():
                bpy.ops.render.render(write_still=True)
            img = bpy.data.images.load(scene.render.filepath)
            background = np.empty(w * h * 4, dtype=np.float32)
            img.pixels.foreach_get(background)
            background = background.reshape(h, w, 4)[::-1, :, :3]
            bpy.data.images.remove(img)
    finally:
        scene.render.resolution_x, scene.render.resolution_y = old
    cam = scene.camera
    view = cam.matrix_world.inverted()
    projection = cam.calc_matrix_camera(bpy.context.evaluated_depsgraph_get(), x=w, y=h)
    offscreen = gpu.types.GPUOffScreen(w, h)
    try:
        with offscreen.bind():
            fb = gpu.state.active_framebuffer_get()
            fb.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
            with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
                gpu.matrix.load_matrix(view)
                gpu.matrix.load_projection_matrix(projection)
                preview.draw_lines(preview_lines.draw_items(data), gpu, batch_for_shader)
            buf = fb.read_color(0, 0, w, h, 4, 0, "FLOAT")
    finally:
        offscreen.free()
    buf.dimensions = w * h * 4
    lines = np.array(buf, dtype=np.float32).reshape(h, w, 4)[::-1]
    alpha = np.clip(lines[..., 3:], 0.0, 1.0)  # drawn with ALPHA blending: rgb is premultiplied
    picture = background * (1.0 - alpha) + np.clip(lines[..., :3], 0.0, 1.0)
    write_png(png, np.ascontiguousarray((np.clip(picture, 0, 1) * 255).astype(np.uint8)))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="where results are written (default: out/demo)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mocap-dir", type=Path, default=None, help=argparse.SUPPRESS)  # the core demo's; unused here
    p.add_argument("--width", type=int, default=480)
    p.add_argument("--height", type=int, default=270)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    try:
        import bpy
    except ImportError:
        print("error: the Blender demo needs the bpy wheel (./nifty.sh demo installs it into .venv)", file=sys.stderr)
        return 1
    from render_demo import FRAMES, _camera, _render_strip, _scene

    _log(f"Blender {bpy.app.version_string} (bpy module, background)", t0)
    args.out.mkdir(parents=True, exist_ok=True)
    scene = _scene(bpy, resolution=(args.width, args.height))
    made, previews = build_and_generate(bpy, args.seed, t0)

    # A sky, the floor under both, a camera per action (looking between the character
    # and its object, where the motion happens).
    world = bpy.data.worlds.new("World")
    world.color = (0.62, 0.68, 0.75)
    scene.world = world
    middle = ((SIT_XY[0] + LIFT_XY[0]) / 2, AHEAD_M / 2)
    bpy.ops.mesh.primitive_plane_add(size=60, location=(middle[0], middle[1], 0))
    floor = bpy.context.active_object
    floor.name, floor.color = "Floor", (0.8, 0.8, 0.78, 1)
    cams = {}
    for action, (character, obj, _) in made.items():
        xy = (0.5 * obj.matrix_world.translation + 0.5 * character.matrix_world.translation)[:2]
        cams[action] = _camera(bpy, scene, tuple(xy), name=f"Camera {action.capitalize()}", floor_size=0,
                               offset=(3.8, -3.8, 2.2))
    pngs = []
    for action, (character, obj, _) in made.items():
        others = [o for a, (c, ob, _) in made.items() if a != action for o in (c, ob)]
        _hide_from_render(others, True)
        scene.camera = cams[action]
        png = args.out / f"blender_{action}.png"
        t = time.perf_counter()
        _render_strip(bpy, scene, png, FRAMES)
        _hide_from_render(others, False)
        pngs.append(png)
        _log(f"rendered frames {', '.join(map(str, FRAMES))} of the {action} ({args.width}x{args.height} each, "
             f"Workbench) in {time.perf_counter() - t:.1f} s -> {png}", t0)
    for action, (character, obj, _) in made.items():
        others = [o for a, (c, ob, _) in made.items() if a != action for o in (c, ob)]
        _hide_from_render(others, True)
        scene.camera = cams[action]
        png = args.out / f"blender_{action}_preview.png"
        t = time.perf_counter()
        try:
            render_preview_picture(bpy, scene, previews[action], png, (2 * args.width, 2 * args.height))
            _log(f"drew the viewport preview of the {action} ({previews[action].num_candidates} candidates) over "
                 f"frame 1 in {time.perf_counter() - t:.1f} s -> {png}", t0)
        except Exception as exc:  # noqa: BLE001 - a picture, not the product: say why and go on
            _log(f"the viewport preview picture of the {action} was skipped: {type(exc).__name__}: {exc}", t0)
        finally:
            _hide_from_render(others, False)
    scene.camera = cams["sit"]
    scene.frame_set(1)
    blend = args.out / "demo_scene.blend"
    bpy.context.preferences.filepaths.save_version = 0  # no demo_scene.blend1 beside it
    bpy.ops.wm.save_as_mainfile(filepath=str(blend.resolve()))
    _log(f"saved {blend} (open it in Blender and press play: "
         f"'{made['sit'][0].name}' sits on '{made['sit'][1].name}', "
         f"'{made['lift'][0].name}' lifts '{made['lift'][1].name}')", t0)
    return 0


if __name__ == "__main__":
    try:
        code = main()
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # bpy 4.5 can deadlock in its exit handlers (see tests/conftest.py)
