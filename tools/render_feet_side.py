"""Pictures of the feet from the side: the same generated candidate keyed onto the NIFTY
character without and with Clean Up Feet (core's finishing pass), seen from low at the
floor's level (feet below the floor are cut off by it), frames 1, 50, 100, 150.

    python tools/render_feet_side.py [--out docs] [--seed 0]

writes <out>/feet_side_sit.png and <out>/feet_side_lift.png: the top row without the
clean-up, the bottom row with it (the add-on's default).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=REPO / "docs")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    import bpy

    from render_demo import FRAMES, _camera, _scene, generate_on, render_frames, write_png
    from nifty_blender.scene_make import add_library_object

    scene = _scene(bpy, resolution=(400, 300))
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    args.out.mkdir(parents=True, exist_ok=True)

    for action, kind in (("sit", "chair"), ("lift", "box")):
        for o in [o for o in bpy.data.objects if o.type == "MESH" and o.parent is None]:
            bpy.data.objects.remove(o, do_unlink=True)
        obj, _ = add_library_object(bpy.context, kind, 0, (0.0, 2.5, 0.0), math.pi)
        job = generate_on(bpy, scene, rig, obj, action, args.seed)
        # side on, at the floor's level: the floor is a line; a sole below it is hidden
        for cam in [o for o in bpy.data.objects if o.type == "CAMERA"]:
            bpy.data.objects.remove(cam, do_unlink=True)
        _camera(bpy, scene, (0.0, 1.25), name="Side", floor_size=14.0, offset=(4.2, 0.0, 0.12))
        rows = []
        for cleanup in (False, True):
            job.inputs.clean_up_feet = cleanup
            job.apply(bpy.context)
            rows.append(render_frames(bpy, scene, FRAMES))
        out = args.out / f"feet_side_{action}.png"
        gap = np.full((6, rows[0].shape[1], 3), 255, np.uint8)
        write_png(out, np.ascontiguousarray(np.concatenate([rows[0], gap, rows[1]], axis=0)))
        print(f"wrote {out} (top: without Clean Up Feet, bottom: with it)", flush=True)
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main())
