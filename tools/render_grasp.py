"""Pictures of a lift's grasp: the last frame of a generated lift keyed onto the NIFTY
character (Clean Up Feet on, the add-on's default) at four objects (a box, a suitcase, a
stool, a table), from the front-side (beyond the object) at hand height and from above.

    python tools/render_grasp.py [--out docs/lift_grasp.png] [--seed 0] [--objects KIND:VARIANT ...]

Two rows of four tiles (front-side, above); run it on two versions of the code and stack
the sheets with ``tools/render_seat_side.py --stack A.png B.png --out C.png``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
OBJECTS = (("box", 0), ("suitcase", 1), ("stool_low_square", 2), ("table", 3))


def main(argv=None) -> int:
    sys.path.insert(0, str(REPO / "tools"))
    from render_demo import library_object

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=REPO / "docs" / "lift_grasp.png")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--objects", nargs="+", type=library_object, default=list(OBJECTS),
                   help="library objects as KIND:VARIANT (default: a box, a suitcase, a stool, a table)")
    args = p.parse_args(argv)
    import bpy

    from render_demo import _camera, _scene, generate_on, render_frames, write_png
    from nifty_blender.scene_make import add_library_object

    scene = _scene(bpy, resolution=(320, 320))
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    side, top = [], []
    for kind, variant in args.objects:
        for o in [o for o in bpy.data.objects if o.type in ("MESH", "CAMERA") and o.parent is None]:
            bpy.data.objects.remove(o, do_unlink=True)
        obj, _ = add_library_object(bpy.context, kind, variant, (0.0, 2.5, 0.0), math.pi)
        job = generate_on(bpy, scene, rig, obj, "lift", args.seed)
        job.apply(bpy.context)
        last = int(rig.animation_data.action.frame_range[1])
        _camera(bpy, scene, (0.0, 2.5), name="Side", floor_size=14.0, offset=(1.9, 1.7, 0.9))
        side.append(render_frames(bpy, scene, (last,)))
        _camera(bpy, scene, (0.0, 2.5), name="Top", floor_size=14.0, offset=(0.25, 0.9, 3.0))
        top.append(render_frames(bpy, scene, (last,)))
        print(f"  {kind}: rendered frame {last}", flush=True)
    gap = np.full((6, sum(t.shape[1] for t in side), 3), 255, np.uint8)
    sheet = np.concatenate([np.concatenate(side, axis=1), gap, np.concatenate(top, axis=1)], axis=0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_png(args.out, np.ascontiguousarray(sheet))
    print(f"wrote {args.out}", flush=True)
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main())
