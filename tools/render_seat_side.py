"""Pictures of the seat from the side: the last frame of a generated sit keyed onto the
NIFTY character (Clean Up Feet on, as the add-on's default) on four seats of rising
height (a chair, a low stool, a bar stool, a table), seen side on at seat level.

    python tools/render_seat_side.py [--out docs/seat_side.png] [--seed 0] [--before-end N]
        [--seats KIND:VARIANT ...]

One row of four tiles; run it on two versions of the code and stack the rows for a
before/after sheet (``--stack A.png B.png --out C.png``).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SEATS = (("chair", 0), ("stool_low_round", 1), ("stool_high_round", 2), ("table", 3))


def main(argv=None) -> int:
    sys.path.insert(0, str(REPO / "tools"))
    from render_demo import library_object

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=REPO / "docs" / "seat_side.png")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--before-end", type=int, default=0, help="render this many frames before the last (the way down)")
    p.add_argument("--stack", nargs="+", type=Path, default=None, help="stack these rows (PNG) into --out")
    p.add_argument("--seats", nargs="+", type=library_object, default=list(SEATS),
                   help="library seats as KIND:VARIANT (default: a chair, a low stool, a bar stool, a table)")
    args = p.parse_args(argv)
    import bpy

    from render_demo import _camera, _scene, generate_on, image_pixels, render_frames, write_png

    if args.stack:
        rows = [image_pixels(bpy, p) for p in args.stack]
        gap = np.full((6, rows[0].shape[1], 3), 255, np.uint8)
        parts = [rows[0]]
        for r in rows[1:]:
            parts += [gap, r]
        write_png(args.out, np.ascontiguousarray(np.concatenate(parts, axis=0)))
        print(f"wrote {args.out}")
        sys.stdout.flush()
        os._exit(0)
    from nifty_blender.scene_make import add_library_object

    scene = _scene(bpy, resolution=(320, 320))
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    tiles = []
    for kind, variant in args.seats:
        for o in [o for o in bpy.data.objects if o.type in ("MESH", "CAMERA") and o.parent is None]:
            bpy.data.objects.remove(o, do_unlink=True)
        obj, _ = add_library_object(bpy.context, kind, variant, (0.0, 2.5, 0.0), math.pi)
        job = generate_on(bpy, scene, rig, obj, "sit", args.seed)
        job.apply(bpy.context)
        last = int(rig.animation_data.action.frame_range[1]) - max(0, args.before_end)
        # side on, a little above the seat: the buttocks over (or in) the seat show
        _camera(bpy, scene, (0.0, 2.4), name="Side", floor_size=14.0, offset=(3.2, 0.0, 0.7))
        tiles.append(render_frames(bpy, scene, (last,)))
        print(f"  {kind}: rendered frame {last}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_png(args.out, np.ascontiguousarray(np.concatenate(tiles, axis=1)))
    print(f"wrote {args.out}", flush=True)
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main())
