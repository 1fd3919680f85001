"""``python -m core metrics``: the paper's metrics for motion files against one object.

    python -m core metrics --motion A.npz [B.npz ...] --mesh chair.obj --action sit \
        [--anchors anchors.npz] [--body-shape average_male] [--json]

The motions (``save_motion_npz`` format) and the mesh share one world frame, metres;
anchors are in the object's canonical frame, placed by ``--object-to-world`` (16
numbers, row-major; default identity). Prints one line per motion and the summary, or
with ``--json`` one JSON object {"motions": [...], "summary": {...}}.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from core.body.template import DEFAULT_SHAPE
from core.errors import InputError
from core.factory.metrics.approach import ACTIONS
from core.factory.metrics.penetration import PENETRATION_METHODS


# Longest motion scored (10 min at 30 fps): memory stays bounded whatever the length (the
# penetration bound is made a chunk of frames at a time), but the time grows with it.
MAX_METRICS_FRAMES = 18_000


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("metrics", help="foot skate, D2O, penetration, skeleton distance, contact IoU")
    p.add_argument("--motion", type=Path, nargs="+", required=True, help="motion .npz files")
    p.add_argument("--mesh", type=Path, required=True, help="the object mesh (.obj, .ply, .stl, ...), metres")
    p.add_argument("--action", choices=ACTIONS, required=True)
    p.add_argument("--anchors", type=Path, default=None, help="anchor poses .npz (object frame)")
    p.add_argument("--object-to-world", type=float, nargs=16, default=None, metavar="M",
                   help="the object's canonical frame in the world, 4x4 row-major")
    p.add_argument("--body-shape", default=DEFAULT_SHAPE, help=f"body template shape (default {DEFAULT_SHAPE})")
    p.add_argument("--contact-tolerance", type=float, default=0.0,
                   help="metres: vertices this close to the object count as contact (default 0: inside only)")
    p.add_argument("--approach-frames", type=int, default=None, help="override N_A")
    p.add_argument("--penetration-method", choices=PENETRATION_METHODS, default="winding",
                   help="exact query for penetration: winding (default, robust to folds) or pseudonormal (faster)")
    p.add_argument("--seed", type=int, default=0, help="seed of the object surface samples")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=main)
    return p


def load_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), faces (T, 3)) of a mesh file, every part merged: core's one loader
    (Z up; glTF turned from Y up)."""
    from core.geometry.mesh_file import load_mesh_file

    return load_mesh_file(path)


def _load_motion(path: Path):
    """A motion file; what its reader assumed (a file in centimetres, ...) printed as a note."""
    import sys
    import warnings

    from core.motion.motion import load_motion_npz
    from core.motion.units import UnitsWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnitsWarning)
        motion, _ = load_motion_npz(path)
    for w in caught:
        if issubclass(w.category, UnitsWarning):
            print(f"note: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return motion


def run(
    motion_paths: list[Path],
    mesh_path: Path,
    action: str,
    anchors_path: Path | None = None,
    *,
    object_to_world: np.ndarray | None = None,
    body_shape: str = DEFAULT_SHAPE,
    contact_tolerance: float = 0.0,
    approach: int | None = None,
    penetration_method: str = "winding",
    seed: int = 0,
) -> dict:
    """The command as a typed call: returns {"motions": [...], "summary": {...}}."""
    from core.factory.metrics.anchors import load_anchors
    from core.factory.metrics.evaluate import compute_metrics, summarize
    from core.factory.metrics.object_geometry import object_geometry

    motions = [(path, _load_motion(path)) for path in motion_paths]  # every file checked before any work
    for path, motion in motions:
        if motion.num_frames > MAX_METRICS_FRAMES:
            raise InputError(
                f"{path} has {motion.num_frames:,} frames ({motion.duration / 60:.1f} min at {motion.fps:g} fps): the "
                f"metrics score one interaction motion (150 frames), at most {MAX_METRICS_FRAMES:,} frames "
                f"({MAX_METRICS_FRAMES / 30 / 60:.0f} min at 30 fps) each (the exact penetration test takes about 30 s "
                "per 1,000 frames on 2 cores). Cut out the interaction to score and save it as its own file")
    vertices, faces = load_mesh(mesh_path)
    obj = object_geometry(vertices, faces, seed=seed)
    anchors = load_anchors(anchors_path) if anchors_path is not None else None
    results = []
    for path, motion in motions:
        m = compute_metrics(motion, action=action, anchors=anchors, obj=obj, object_to_world=object_to_world,
                            body_shape=body_shape, approach=approach, contact_tolerance=contact_tolerance,
                            penetration_method=penetration_method)
        results.append((str(path), m))
    return {
        "motions": [{"motion": p, **m.as_dict()} for p, m in results],
        "summary": summarize([m for _, m in results]).as_dict(),
    }


def main(args: argparse.Namespace) -> int:
    matrix = None
    if args.object_to_world is not None:
        matrix = np.asarray(args.object_to_world, dtype=np.float64).reshape(4, 4)
        if not np.allclose(matrix[3], [0, 0, 0, 1]):
            raise InputError("--object-to-world must be an affine 4x4 matrix (last row 0 0 0 1)")
    report = run(args.motion, args.mesh, args.action, args.anchors, object_to_world=matrix,
                 body_shape=args.body_shape, contact_tolerance=args.contact_tolerance,
                 approach=args.approach_frames, penetration_method=args.penetration_method, seed=args.seed)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    for row in report["motions"]:
        print(f"{row['motion']}: skate {row['foot_skate']:.3f} cm/frame, D2O {row['d2o_m'] * 100:.1f} cm, "
              f"penetration {row['penetration_m'] * 100:.1f} cm (first {row['approach_frames']} frames)"
              + ("" if row["skeleton_distance_m"] is None else f", skel. dist {row['skeleton_distance_m']:.3f} m")
              + ("" if row["contact_iou"] is None else f", contact IoU {row['contact_iou']:.2f}")
              + (f", TIPPED OVER in {row['tipped_frames']} frames" if row["tipped_frames"] else ""))
    s = report["summary"]
    fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
    print(f"summary over {s['num_motions']} motions: foot skate {fmt(s['foot_skate'], '.3f')}, "
          f"%D2O<=2cm {fmt(s['pct_d2o_within_2cm'], '.1f')}, D2O p95 {fmt(s['d2o_p95_m'], '.3f')} m, "
          f"skel. dist {fmt(s['skeleton_distance_m'], '.3f')} m, contact IoU {fmt(s['contact_iou'], '.2f')}, "
          f"%pen<=2cm {fmt(s['pct_penetration_within_2cm'], '.1f')} (of {s['num_reaching']} reaching), "
          f"tipped over {fmt(s['pct_tipped'], '.1f')}%")
    return 0
