"""``python -m core demo``: the README's main job on the built-in defaults.

1. If the CMU motion capture is at hand, load it and print what was loaded (the training
   data; the product itself does not need it).
2. Generate a sit on a library chair and a lift of a library box with the shipped
   default weights, write each as the shared .npz and as BVH, and print their scores
   and distance to the object.
3. Draw both as stick figures (top and side views) into a PNG.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="the main job on the built-in defaults (see README)")
    p.add_argument("--mocap-dir", type=Path, default=None, help="folder of CMU BVH files (default: ../shared/mocap/cmu)")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="where results are written (default: out/demo)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(handler=_run)


def _place(vertices: np.ndarray, yaw_deg: float, xy: tuple[float, float]) -> np.ndarray:
    """Put a library object (canonical frame) somewhere in the world."""
    from core.rotations import matrix_about_z

    rot = matrix_about_z(np.array(np.radians(yaw_deg)))
    return vertices @ rot.T + np.array([xy[0], xy[1], 0.0])


def _run(args: argparse.Namespace) -> int:
    from core.commands.demo_picture import write_motion_picture
    from core.generate import GenerationRequest, generate_interaction
    from core.geometry.mesh_distance import MeshQuery
    from core.factory.mocap.cached_set import default_mocap_dir
    from core.io.motion_bvh import write_motion_bvh
    from core.motion.motion import save_motion_npz
    from core.objects import make_object

    if args.mocap_dir is not None or default_mocap_dir() is not None:
        from core.commands.mocap import report

        report(args.mocap_dir, None)
    else:
        print("motion capture not found (only needed for training): skipping the mocap report")

    args.out.mkdir(parents=True, exist_ok=True)
    scenes = [
        ("sit", make_object("chair", seed=args.seed), 30.0, (1.5, 0.5)),
        ("lift", make_object("box", seed=args.seed), -60.0, (-1.0, 1.0)),
    ]
    picture = []
    for action, obj, yaw, xy in scenes:
        vertices = _place(np.asarray(obj.vertices, dtype=np.float64), yaw, xy)
        start = time.perf_counter()
        result = generate_interaction(
            GenerationRequest(action=action, vertices=vertices, faces=np.asarray(obj.faces), seed=args.seed)
        )
        elapsed = time.perf_counter() - start
        motion = result.best_motion
        base = args.out / f"{action}_{obj.kind}"
        save_motion_npz(base.with_suffix(".npz"), motion, scores=result.scores, best=np.int64(result.best))
        write_motion_bvh(base.with_suffix(".bvh"), motion)
        d2o = float(MeshQuery(vertices, np.asarray(obj.faces)).unsigned_distance(motion.joints()[-1]).min())
        print(
            f"{action} on {obj.kind}: {len(result.motions)} candidates in {elapsed:.1f} s, best score "
            f"{result.scores[result.best]:.4f}, last-frame joint-to-object distance {d2o * 100:.1f} cm -> "
            f"{base.with_suffix('.npz')}, {base.with_suffix('.bvh')}"
        )
        picture.append((action, motion, vertices, np.asarray(obj.faces)))
    png = args.out / "demo.png"
    write_motion_picture(png, picture)
    print(f"picture: {png}")
    return 0
