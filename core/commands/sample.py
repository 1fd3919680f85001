"""``python -m core sample``: generate a sit or lift motion for a mesh.

    python -m core sample --action sit --mesh CHAIR.obj --samples 10 --seed 0 \\
        [--steps N] [--guidance A] [--cfg S] [--start X Y --facing DEG] \\
        [--front auto|+x|-x|+y|-y] --out MOTION.npz [--bvh MOTION.bvh]

The mesh file's coordinates are the world (metres, Z up). The .npz is the shared motion
format (``core.motion.save_motion_npz``) of the best candidate, plus ``scores`` (N,)
every candidate's final ranking score (the guidance's: G plus the contact penalty
where the weights ask for it), ``best`` the kept one's index, ``candidate_joints``
(N, F, 22, 3) all candidates' world joint positions (the kept one's finished, as the
motion; the others as sampled, their feet not finished -- ~17 ms a candidate, issue 18;
``--finish-all`` finishes them too) and ``fronts`` (N,) the object front each candidate
assumed.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np


def add_parser(sub) -> None:
    p = sub.add_parser("sample", help="generate a sit/lift motion for a mesh")
    _configure(p)
    p.set_defaults(handler=_run)


def _configure(p: argparse.ArgumentParser) -> None:
    from core.generate.limits import (CFG_RANGE, GUIDANCE_RANGE, MAX_SAMPLES, MAX_SEED, MAX_STEPS, finite_float,
                                      float_in, int_in)

    p.add_argument("--action", choices=("sit", "lift"), required=True)
    p.add_argument("--mesh", type=Path, required=True, help="object mesh (.obj/.ply/.stl/.glb/...), metres, Z up (glTF: Y up, turned to Z up), standing on the floor (z = 0); for --action lift also on a table or shelf 0.35-1.0 m up (then the lift_raised weights, unless --weights)")
    p.add_argument("--samples", type=int_in(1, MAX_SAMPLES), default=10, help=f"candidates, 1..{MAX_SAMPLES}")
    p.add_argument("--seed", type=int_in(0, MAX_SEED), default=0)
    p.add_argument("--steps", type=int_in(1, MAX_STEPS), default=None,
                   help=f"DDIM steps, 1..{MAX_STEPS} (default: the model's)")
    p.add_argument("--ancestral", action="store_true", help="the paper's 1000 ancestral DDPM steps")
    p.add_argument("--guidance", type=float_in(*GUIDANCE_RANGE), default=None,
                   help=f"interaction-field guidance strength alpha, {GUIDANCE_RANGE[0]:g}..{GUIDANCE_RANGE[1]:g} (0: off)")
    p.add_argument("--gradient", choices=("x0", "input"), default="x0",
                   help="guidance gradient on the clean estimate (cheap) or through the denoiser (paper)")
    p.add_argument("--cfg", type=float_in(*CFG_RANGE), default=None,
                   help=f"classifier-free guidance scale, {CFG_RANGE[0]:g}..{CFG_RANGE[1]:g} (1: off)")
    p.add_argument("--start", type=finite_float, nargs=2, metavar=("X", "Y"), default=None)
    p.add_argument("--facing", type=finite_float, default=None, metavar="DEG", help="0 = facing +Y, 90 = facing -X")
    p.add_argument("--front", default="auto", choices=("auto", "+x", "-x", "+y", "-y"))
    p.add_argument("--weights", type=Path, default=None, help="weights folder (default: core/weights/<action>)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--bvh", type=Path, default=None)
    p.add_argument("--finish-all", action="store_true",
                   help="finish every candidate in candidate_joints (default: the kept one; the others as sampled)")
    p.set_defaults(usage_error=p.error)


def check_outputs(args: argparse.Namespace) -> None:
    """Before any work: every output's folder exists and is writable, and no output
    is an input (``--out`` equal to ``--mesh`` would overwrite the user's mesh)."""
    outs = [("--out", args.out)] + ([("--bvh", args.bvh)] if args.bvh is not None else [])
    mesh = args.mesh.resolve()
    for flag, path in outs:
        folder = path.resolve().parent
        if path.resolve() == mesh:
            args.usage_error(f"{flag} {path} is the input mesh: writing there would overwrite it; name another file")
        if path.is_dir():
            args.usage_error(f"{flag} {path} is a folder: name a file")
        if not folder.is_dir():
            args.usage_error(f"{flag} {path}: the folder {folder} does not exist")
        if not os.access(folder, os.W_OK):
            args.usage_error(f"{flag} {path}: the folder {folder} is not writable")
    if args.bvh is not None and args.bvh.resolve() == args.out.resolve():
        args.usage_error("--bvh and --out name the same file")


def load_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The mesh file as world metres, Z up (glTF turned from Y up): core's one loader."""
    from core.geometry.mesh_file import load_mesh_file

    return load_mesh_file(path)


def candidate_joints(result, finish_all: bool = False) -> np.ndarray:
    """(N, F, 22, 3) float32: the kept candidate finished, the others as sampled (all
    finished with ``finish_all``)."""
    motions = result.motions
    raw = getattr(motions, "raw", None)
    picked = [motions[i] if finish_all or raw is None or i == result.best else raw(i) for i in range(len(motions))]
    return np.stack([m.joints() for m in picked]).astype(np.float32)


def _run(args: argparse.Namespace) -> int:
    from core.collector import QuietStartUp

    check_outputs(args)
    with QuietStartUp() as start_up:  # no collector passes over what the imports create (0.2 s)
        return _sample(args, start_up)


def _sample(args: argparse.Namespace, start_up) -> int:
    from core import threads

    threads.apply_policy()  # imports torch: after the cheap checks
    from core.generate import GenerationRequest, generate_interaction
    from core.motion.motion import save_motion_npz

    start_up.done()
    vertices, faces = load_mesh(args.mesh)
    request = GenerationRequest(
        action=args.action, vertices=vertices, faces=faces,
        start_xy=tuple(args.start) if args.start else None, facing_deg=args.facing,
        num_samples=args.samples, seed=args.seed, steps=args.steps, guidance=args.guidance, cfg=args.cfg,
        front=args.front, gradient=args.gradient, ancestral=args.ancestral,
        weights_dir=str(args.weights) if args.weights else None,
    )
    t0 = time.perf_counter()
    result = generate_interaction(request)
    elapsed = time.perf_counter() - t0
    best = result.best_motion
    save_motion_npz(
        args.out, best, scores=result.scores.astype(np.float32), best=np.int64(result.best),
        candidate_joints=candidate_joints(result, args.finish_all),
        fronts=np.array(result.fronts),
    )
    if args.bvh is not None:
        from core.io.motion_bvh import write_motion_bvh

        write_motion_bvh(args.bvh, best)  # Y up as Blender's importer expects
    print(f"wrote {args.out}: {best.num_frames} frames, best of {len(result.motions)} candidates "
          f"(score {result.scores[result.best]:.4f}, front {result.fronts[result.best]}) in {elapsed:.1f} s")
    return 0
