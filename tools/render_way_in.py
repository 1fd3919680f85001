"""Pictures of the way in: evaluation scenes keyed onto the NIFTY character as
``tools/eval_keyed.py`` keys them (Generate, 10 candidates, Clean Up Feet), frames of the
sit-down seen from the side and from above: where the feet stand and swing beside a
solid seat.

    python tools/render_way_in.py [--action sit] [--scene lib:16] [--frames 93 99 105] [--out docs/way_in.png]
                                  [--data DATA/val] [--raise H] [--weights FOLDER]

``lib:N``: the N-th of the 100 library scenes of the action; ``gen:N``: the N-th of its
20 generalisation ones (``--action lift``: a lift's last frames, the hands at the object);
``val:N``: the N-th of 24 held-out scenes of ``--data``. ``--raise H`` stands the object
on a table H m high (drawn grey: ``eval_keyed.table_boxes``, the table it scores; only the
object is the target).
One row: the frames from the side, then from above (one scene per
run: a second character keyed in the same Blender session did not render). Run it per
scene and on two versions of the code, and stack the rows (``tools/render_seat_side.py
--stack``).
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
    sys.path.insert(0, str(REPO / "tools"))
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--action", choices=("sit", "lift"), default="sit")
    p.add_argument("--scene", default="lib:16")
    p.add_argument("--frames", nargs="+", type=int, default=[96, 105, 114])
    p.add_argument("--out", type=Path, default=REPO / "docs" / "way_in.png")
    p.add_argument("--data", type=Path, default=None)
    p.add_argument("--raise", dest="raise_m", type=float, default=None)
    p.add_argument("--weights", type=Path, default=None, help="a folder holding sit/ and/or lift/ (as eval_keyed's)")
    p.add_argument("--steps", type=int, default=None, help="the panel's Steps (default: its own)")
    args = p.parse_args(argv)
    import bpy

    import eval_keyed as ek
    from render_demo import _camera, _scene, render_frames, write_png

    from core.factory.evaluation.scenes import scenes_from_dataset, scenes_from_library
    from core.generate import is_raised, load_models
    from core.skeleton import Skeleton
    from nifty_blender import job as job_mod

    scene = _scene(bpy, resolution=(260, 260))
    if args.weights is not None:
        ek._use_weights(args.weights.resolve())
    skeleton = Skeleton.template()
    start = load_models(args.action).start_pose.state(skeleton).numpy()
    sets = {"lib": lambda: scenes_from_library(args.action, 100, start, skeleton.offsets, 0),
            "gen": lambda: ek._generalisation_scenes(args.action, 20, 0, start, skeleton.offsets),
            "val": lambda: scenes_from_dataset(args.data, 24, 0)}
    rows = []
    for name in [args.scene]:   # (one per run, see above)
        which, index = name.split(":")
        test = sets[which]()[int(index)]
        if args.raise_m:
            import dataclasses

            test = dataclasses.replace(test, vertices=np.asarray(test.vertices) + [0.0, 0.0, args.raise_m])
        for o in list(bpy.data.objects):
            bpy.data.objects.remove(o, do_unlink=True)
        rig, _ = ek._character(bpy)
        person = np.linalg.inv(test.object_pose)
        rig.location = (float(person[0, 3]), float(person[1, 3]), 0.0)
        rig.rotation_euler = (0.0, 0.0, math.atan2(person[1, 0], person[0, 0]))
        obj = ek._mesh_object(bpy, test.kind, test.vertices, test.faces)
        obj.color = (0.85, 0.45, 0.3, 1.0)
        v = np.asarray(test.vertices)
        if is_raised(v):   # a raised object: the table it stands on, as eval_keyed scores it
            from core.factory.anchors.objects import union_of_boxes

            tv, tf = union_of_boxes(ek.table_boxes(v))
            table = ek._mesh_object(bpy, "table", tv, tf)
            table.color = (0.6, 0.6, 0.62, 1.0)
        bpy.context.view_layer.update()
        s = scene.nifty
        s.target, s.character, s.object_front = obj, rig, "AUTO"
        s.candidates, s.seed, s.clean_up_feet = 10, int(index), True
        if args.steps is not None:
            s.steps = args.steps
        job = job_mod.new_job(bpy.context, args.action, generator=job_mod.nifty_steps)
        job.run()
        job.apply(bpy.context)
        # framed between the object and where the character is in the middle frame
        scene.frame_set(args.frames[len(args.frames) // 2])
        pelvis = np.array(rig.matrix_world) @ np.array([*rig.pose.bones["pelvis"].head, 1.0])
        centre = 0.5 * (np.asarray(test.vertices)[:, :2].mean(0) + pelvis[:2])
        tiles = []
        _camera(bpy, scene, centre, name="Side", floor_size=14.0, offset=(2.6, 0.0, 0.9))
        tiles.append(render_frames(bpy, scene, tuple(args.frames)))
        _camera(bpy, scene, centre, name="Above", floor_size=0.0, offset=(0.0, 0.01, 4.0))
        tiles.append(render_frames(bpy, scene, tuple(args.frames)))
        rows.append(np.concatenate(tiles, axis=1))
        print(f"  {name} {test.kind}: rendered frames {args.frames}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_png(args.out, np.ascontiguousarray(rows[0]))
    print(f"wrote {args.out}", flush=True)
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main())
