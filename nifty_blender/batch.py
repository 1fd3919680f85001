"""Headless batch generation.

Inside Blender::

    blender -b scene.blend -P <extension>/batch.py -- --target Chair --armature Rig \\
        --action sit --samples 10 --seed 0 --out result.blend [--bvh out.bvh]

With the ``bpy`` module::

    python -m nifty_blender.batch --blend scene.blend --target Chair --armature Rig ...

``--target`` may be given several times (or as a comma-separated list): each target gets
its own Action (and BVH file, suffixed with the target's name when there are several).
Exit status: 0 on success, 1 when a generation fails (the message says why), 2 for bad
arguments (a value outside what the panel accepts is refused with the allowed range, never
clamped; output folders must exist and be writable).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="nifty batch",
        description="Generate NIFTY sit/lift motions onto an armature in a .blend file, headless.")
    p.add_argument("--blend", help="the .blend to open (inside Blender: the file given to blender -b)")
    p.add_argument("--target", action="append", required=True,
                   help="mesh object to sit on / lift; repeat or comma-separate for several")
    p.add_argument("--armature", help="the character's armature object (default: the only armature)")
    p.add_argument("--action", choices=("sit", "lift"), default="sit")
    p.add_argument("--samples", type=int, default=10, help="candidates sampled (the best is keyed)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=None, help="sampler steps (default: the panel's)")
    p.add_argument("--guidance", type=float, default=None)
    p.add_argument("--cfg", type=float, default=None)
    p.add_argument("--duration", type=float, default=None,
                   help="seconds, 3-8 (default: the scene's setting, 5): the keyed Action's length; the "
                        "approach is slowed down or sped up to fit, the sit or lift itself keeps its speed")
    p.add_argument("--front", choices=("AUTO", "POS_Y", "NEG_Y", "POS_X", "NEG_X"), default=None,
                   help="the object's front axis (default: auto)")
    p.add_argument("--start", help="an Empty to start from (default: where the character stands)")
    p.add_argument("--frame", type=int, default=None, help="first frame of the motion (default: current)")
    p.add_argument("--nla", action="store_true", help="push the Actions to NLA tracks")
    p.add_argument("--out", help="save the result as this .blend (default: do not save)")
    p.add_argument("--bvh", help="also write the keyed motion as BVH (our 22 joints, Y up, End Sites; "
                                 "the scene's frame rate)")
    p.add_argument("--bvh-units", choices=("m", "cm"), default="m",
                   help="units of the BVH file: metres (default; Blender's importer at scale 1) or centimetres")
    return p


def _script_args(argv: list[str]) -> list[str]:
    """Blender passes its own arguments too; ours follow '--'."""
    return argv[argv.index("--") + 1:] if "--" in argv else argv[1:]


def _addon():
    """The add-on package: this file's package, or the enabled extension, or the folder
    this file lives in (run as ``-P .../batch.py``)."""
    if __package__:
        return importlib.import_module(__package__)
    for name, mod in list(sys.modules.items()):
        if name.startswith("bl_ext.") and name.count(".") == 2 and hasattr(mod, "job"):
            return mod
    here = os.path.dirname(os.path.abspath(__file__))
    parent, name = os.path.split(here)
    if parent not in sys.path:
        sys.path.insert(0, parent)
    return importlib.import_module(name)


class BatchError(Exception):
    pass


class BatchUsageError(BatchError):
    """An argument outside what the add-on accepts (exit 2, like argparse's errors)."""


def _check_setting(settings, name: str, value, flag: str) -> None:
    """Refuse, with the allowed range, a value the panel's property would clamp or that is
    not a finite number (the property's own hard limits decide)."""
    import math

    prop = settings.bl_rna.properties[name]
    if prop.type in ("INT", "FLOAT"):
        if isinstance(value, float) and not math.isfinite(value):
            raise BatchUsageError(f"{flag} must be a finite number, got {value}")
        lo, hi = prop.hard_min, prop.hard_max
        if not lo <= value <= hi:
            raise BatchUsageError(f"{flag} {value:g} is outside the allowed {lo:g}..{hi:g}")


def _check_output(flag: str, path: str | None) -> None:
    if not path:
        return
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise BatchUsageError(f"{flag} {path} is a folder: name a file")
    if not os.path.isdir(folder):
        raise BatchUsageError(f"{flag} {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise BatchUsageError(f"{flag} {path}: the folder {folder} is not writable")


def run(args, generator=None) -> list[str]:
    """Open, generate, key, save. ``generator``: the generator of the jobs (None: the
    registered runtime's, i.e. the product's; tests pass their stand-in)."""
    import bpy

    _check_output("--out", args.out)
    _check_output("--bvh", args.bvh)
    if args.blend:
        if not os.path.isfile(args.blend):
            raise BatchError(f"no such .blend file: {args.blend}")
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(args.blend))
    addon = _addon()
    if not hasattr(bpy.types.Scene, "nifty"):
        addon.register()
    job_mod = importlib.import_module(addon.__name__ + ".job")
    errors = importlib.import_module(addon.__name__ + ".core_access")
    export = importlib.import_module(addon.__name__ + ".bvh_export")
    scene_read = importlib.import_module(addon.__name__ + ".scene_read")
    context = bpy.context
    scene = context.scene
    settings = scene.nifty
    for name, value in (("candidates", args.samples), ("seed", args.seed), ("steps", args.steps),
                        ("guidance", args.guidance), ("cfg", args.cfg), ("duration", args.duration),
                        ("object_front", args.front)):
        if value is not None:
            _check_setting(settings, name, value, "--" + {"candidates": "samples", "object_front": "front"}.get(name, name))
            setattr(settings, name, value)
    settings.push_to_nla = bool(args.nla)
    if args.frame is not None:
        scene.frame_set(args.frame)
    if args.start:
        empty = bpy.data.objects.get(args.start)
        if empty is None or empty.type != "EMPTY":
            raise BatchError(f"--start {args.start!r} is not an Empty in the file")
        settings.start_mode, settings.start_empty = "EMPTY", empty
    armature = None
    if args.armature:
        armature = bpy.data.objects.get(args.armature)
        if armature is None:
            raise BatchError(f"no object named {args.armature!r} (armatures in the file: "
                             f"{', '.join(o.name for o in bpy.data.objects if o.type == 'ARMATURE') or 'none'})")
    targets = [t.strip() for group in args.target for t in group.split(",") if t.strip()]
    done = []
    for name in targets:
        target = bpy.data.objects.get(name)
        if target is None:
            raise BatchError(f"no object named {name!r} in the file")
        try:
            job = job_mod.new_job(context, args.action, target=target, armature=armature, settings=settings,
                                  generator=generator)
            inputs = job.inputs
            job.run()
            action, _ = job.apply(context)
        except Exception as exc:  # noqa: BLE001
            if errors.is_user_error(exc):
                raise BatchError(f"{name}: {exc}") from exc
            raise
        print(f"nifty batch: {name}: keyed '{action.name}' on '{inputs.armature_name}' "
              f"({job.seconds:.1f} s, generator {job.generator})", flush=True)
        if job.frames_note:
            print(f"nifty batch: warning: {name}: {job.frames_note}", file=sys.stderr, flush=True)
        if args.bvh:
            path = args.bvh
            if len(targets) > 1:
                root, ext = os.path.splitext(args.bvh)
                path = f"{root}_{bpy.path.clean_name(name)}{ext or '.bvh'}"
            export.write_bvh(job.result.motions[job.result.best], path, fps=scene_read.scene_fps(scene),
                             units=args.bvh_units, duration_s=inputs.duration_s)
            print(f"nifty batch: wrote {path}", flush=True)
        done.append(action.name)
    if args.out:
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(args.out), copy=True)
        print(f"nifty batch: saved {args.out}", flush=True)
    return done


def main(argv: list[str] | None = None, generator=None) -> int:
    """The command line (``argv``: Blender's or Python's, ours after '--' if any).
    ``generator``: see :func:`run`."""
    argv = sys.argv if argv is None else argv
    try:
        args = _parser().parse_args(_script_args(argv))
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0)
    try:
        run(args, generator)
    except BatchUsageError as exc:
        print(f"nifty batch: error: {exc}", file=sys.stderr, flush=True)
        return 2
    except BatchError as exc:
        print(f"nifty batch: error: {exc}", file=sys.stderr, flush=True)
        return 1
    except Exception as exc:  # noqa: BLE001 -- never let an exception reach bpy's exit (it crashed there)
        import traceback

        traceback.print_exc()
        print(f"nifty batch: error: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        return 1
    return 0


def _exit(code: int) -> None:
    # bpy 4.5 can hang in its C++ exit handlers (audio device thread); leave directly.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    _exit(main())
