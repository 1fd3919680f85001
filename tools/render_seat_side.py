"""Pictures of the seat from the side: the last frame of a generated sit keyed onto the
NIFTY character (Clean Up Feet on, as the add-on's default) on four seats of rising
height (a chair, a low stool, a bar stool, a table), seen side on at seat level.

    python tools/render_seat_side.py [--out docs/seat_side.png] [--seed 0] [--frame -1]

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


def _stack(paths, out: Path) -> None:
    import zlib
    import struct

    from render_demo import write_png

    rows = []
    for p in paths:
        data = Path(p).read_bytes()
        w, h = struct.unpack(">II", data[16:24])
        chunks, i = [], 8
        while i < len(data):
            n = struct.unpack(">I", data[i:i + 4])[0]
            if data[i + 4:i + 8] == b"IDAT":
                chunks.append(data[i + 8:i + 8 + n])
            i += 12 + n
        raw = zlib.decompress(b"".join(chunks))
        stride = w * 3 + 1
        rows.append(np.frombuffer(raw, np.uint8).reshape(h, stride)[:, 1:].reshape(h, w, 3))
    gap = np.full((6, rows[0].shape[1], 3), 255, np.uint8)
    parts = [rows[0]]
    for r in rows[1:]:
        parts += [gap, r]
    write_png(out, np.ascontiguousarray(np.concatenate(parts, axis=0)))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=REPO / "docs" / "seat_side.png")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--stack", nargs="+", type=Path, default=None, help="stack these rows (PNG) into --out")
    args = p.parse_args(argv)
    sys.path.insert(0, str(REPO / "tools"))
    if args.stack:
        _stack(args.stack, args.out)
        print(f"wrote {args.out}")
        return 0
    import bpy

    from render_demo import _camera, _render_strip, _scene, write_png
    from nifty_blender import job as job_mod
    from nifty_blender.scene_make import add_library_object

    scene = _scene(bpy, resolution=(320, 320))
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    import tempfile

    tiles = []
    with tempfile.TemporaryDirectory() as tmp:
        for kind, variant in SEATS:
            for o in [o for o in bpy.data.objects if o.type in ("MESH", "CAMERA") and o.parent is None]:
                bpy.data.objects.remove(o, do_unlink=True)
            obj, _ = add_library_object(bpy.context, kind, variant, (0.0, 2.5, 0.0), math.pi)
            rig.animation_data_clear()
            for bone in rig.pose.bones:
                bone.matrix_basis.identity()
            scene.frame_set(1)
            bpy.context.view_layer.update()
            s = scene.nifty
            s.target, s.character, s.candidates, s.seed, s.object_front = obj, rig, 10, args.seed, "AUTO"
            job = job_mod.new_job(bpy.context, "sit", generator=job_mod.nifty_steps)
            job.run()
            job.apply(bpy.context)
            last = int(rig.animation_data.action.frame_range[1])
            # side on, a little above the seat: the buttocks over (or in) the seat show
            _camera(bpy, scene, (0.0, 2.4), name="Side", floor_size=14.0, offset=(3.2, 0.0, 0.7))
            strip = Path(tmp) / f"{kind}.png"
            _render_strip(bpy, scene, strip, (last,))
            img = bpy.data.images.load(str(strip))
            w, h = img.size
            px = np.empty(w * h * 4, dtype=np.float32)
            img.pixels.foreach_get(px)
            tiles.append((np.clip(px.reshape(h, w, 4)[::-1, :, :3], 0, 1) * 255).astype(np.uint8))
            bpy.data.images.remove(img)
            print(f"  {kind}: rendered frame {last}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_png(args.out, np.ascontiguousarray(np.concatenate(tiles, axis=1)))
    print(f"wrote {args.out}", flush=True)
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main())
