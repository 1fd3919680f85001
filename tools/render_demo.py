"""Render frames of a generated sit and lift through the add-on, headless (Workbench).

    .venv/bin/python tools/render_demo.py --action sit [--out docs] [--blend out/demo/demo.blend]
    .venv/bin/python tools/render_demo.py --action lift

Builds the demo scene on an empty file (Add NIFTY Character, a library chair or box),
runs Generate Sit or Generate Lift through the add-on's operators, renders four frames
with the Workbench engine and writes them side by side as ``<out>/blender_<action>.png``.
One action per process: a second factory reset in the same bpy process hung here.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

FRAMES = (1, 50, 100, 150)


def library_object(text: str) -> tuple[str, int]:
    """An argparse type: ``KIND:VARIANT`` (a library object, e.g. ``table:2``) -> (kind, variant)."""
    kind, _, variant = text.partition(":")
    if not kind or not variant.lstrip("-").isdigit():
        raise argparse.ArgumentTypeError(f"{text!r}: give a library object as KIND:VARIANT, e.g. table:2")
    return kind, int(variant)


def _scene(bpy, fps=30, resolution=(480, 480)):
    """An empty factory scene with the add-on registered and Workbench set up. Call it
    once per process (a second factory reset in the same bpy process hung here)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    import nifty_blender

    nifty_blender.register()
    scene = bpy.context.scene
    scene.render.fps = fps
    scene.render.fps_base = 1.0
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "OBJECT"
    scene.display.shading.show_shadows = True
    return scene


def _camera(bpy, scene, target_xy, name="Camera", floor_size=12.0, offset=(4.5, -4.5, 2.6)):
    """A camera at ``target_xy + offset`` looking at ``target_xy`` (0.8 m up), made the
    scene's camera, and (floor_size > 0) a floor plane under it."""
    cam_data = bpy.data.cameras.new(name)
    cam = bpy.data.objects.new(name, cam_data)
    scene.collection.objects.link(cam)
    cam.location = (target_xy[0] + offset[0], target_xy[1] + offset[1], offset[2])
    direction = [target_xy[0] - cam.location[0], target_xy[1] - cam.location[1], 0.8 - cam.location[2]]
    yaw = math.atan2(direction[1], direction[0])
    pitch = math.atan2(direction[2], math.hypot(direction[0], direction[1]))
    cam.rotation_euler = (math.pi / 2 + pitch, 0.0, yaw - math.pi / 2)
    scene.camera = cam
    if floor_size > 0:
        bpy.ops.mesh.primitive_plane_add(size=floor_size, location=(target_xy[0], target_xy[1], 0))
        bpy.context.active_object.color = (0.8, 0.8, 0.78, 1)
    return cam


@contextlib.contextmanager
def _quiet():
    """Silence Blender's own output (its per-render "Saved:"/"Time:" lines and the EGL
    messages of the first headless render) at the file-descriptor level; what it said
    is printed if the block fails."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with tempfile.TemporaryFile() as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        except BaseException:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            log.seek(0)
            sys.stderr.write(log.read().decode(errors="replace")[-4000:])
            raise
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def write_png(path, image) -> None:
    """(H, W, 3) uint8 -> an RGB PNG: the one PNG writer, at the level for rendered frames."""
    from core.factory.pictures.library_sheet import write_png as _write_png

    _write_png(path, image, level=6)


def image_pixels(bpy, path) -> "np.ndarray":
    """(H, W, 3) uint8 of an image file, top row first, read by Blender."""
    import numpy as np

    img = bpy.data.images.load(str(path))
    try:
        w, h = img.size
        px = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    return (np.clip(px.reshape(h, w, 4)[::-1, :, :3], 0, 1) * 255).astype(np.uint8)


def render_frames(bpy, scene, frames=FRAMES, quiet=True) -> "np.ndarray":
    """(H, W * len(frames), 3) uint8: ``frames`` rendered with the scene's camera, side by side."""
    import numpy as np

    tiles = []
    with tempfile.TemporaryDirectory() as tmp:
        for frame in frames:
            scene.frame_set(frame)
            scene.render.filepath = os.path.join(tmp, f"f{frame}.png")
            with _quiet() if quiet else contextlib.nullcontext():
                bpy.ops.render.render(write_still=True)
            tiles.append(image_pixels(bpy, scene.render.filepath))
    return np.ascontiguousarray(np.concatenate(tiles, axis=1))


def _render_strip(bpy, scene, out_png: Path, frames=FRAMES, quiet=True) -> None:
    """Render ``frames`` with the scene's camera and write them side by side as a PNG."""
    write_png(out_png, render_frames(bpy, scene, frames, quiet))


def generate_on(bpy, scene, rig, obj, action: str, seed: int, candidates: int = 10):
    """Generate ``action`` for ``rig`` on ``obj`` through the add-on (Front Auto), with the
    character back in its rest pose where it stood; returns the finished job (not keyed)."""
    from nifty_blender import job as job_mod

    rig.animation_data_clear()
    for bone in rig.pose.bones:
        bone.matrix_basis.identity()
    scene.frame_set(1)
    bpy.context.view_layer.update()
    s = scene.nifty
    s.target, s.character, s.candidates, s.seed, s.object_front = obj, rig, candidates, seed, "AUTO"
    job = job_mod.new_job(bpy.context, action, generator=job_mod.nifty_steps)
    job.run()
    return job


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=REPO / "docs")
    p.add_argument("--action", choices=("sit", "lift"), default="sit")
    p.add_argument("--blend", type=Path, default=None, help="also save the scene here")
    args = p.parse_args(argv)
    import bpy

    args.out.mkdir(parents=True, exist_ok=True)
    scenes = {"sit": ("chair", (0.0, 1.2)), "lift": ("box", (0.0, 1.2))}
    for action, (kind, place) in [(args.action, scenes[args.action])]:
        scene = _scene(bpy)
        scene.cursor.location = (0, 0, 0)
        bpy.ops.nifty.add_character()
        character = bpy.context.active_object
        scene.cursor.location = (place[0], place[1], 0)
        bpy.ops.nifty.add_object(kind=kind)
        obj = bpy.context.active_object
        obj.rotation_euler = (0, 0, math.pi)  # its front (+Y) towards the character
        obj.color = (0.55, 0.35, 0.2, 1) if kind == "chair" else (0.7, 0.6, 0.4, 1)
        scene.nifty.target, scene.nifty.character = obj, character
        result = bpy.ops.nifty.generate_sit() if action == "sit" else bpy.ops.nifty.generate_lift()
        if result != {"FINISHED"}:
            print(f"error: Generate {action} returned {result}", file=sys.stderr)
            return 1
        _camera(bpy, scene, place)
        png = args.out / f"blender_{action}.png"
        _render_strip(bpy, scene, png)
        print(f"wrote {png}")
        if args.blend is not None:
            args.blend.parent.mkdir(parents=True, exist_ok=True)
            bpy.ops.wm.save_as_mainfile(filepath=str(args.blend.with_name(f"{args.blend.stem}_{action}.blend")))
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # bpy 4.5 can deadlock in its exit handlers (see tests/conftest.py)
