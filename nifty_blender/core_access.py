"""The one place where the add-on imports ``core``, and the errors a user can act on.

Every other module of the add-on reaches ``core`` through :func:`core` with a short
name from :data:`CORE_MODULES`, so renaming a module inside ``core`` is one edit of that
table. ``core`` (and with it torch) is imported lazily, on first use, so enabling the
extension stays fast. In the built extension ``core`` is vendored as the private
sub-package ``_nifty_core`` (see build.py); in a source checkout the top-level ``core``
package is used.

Errors: everything a user can cause raises ``core``'s :class:`NiftyError` (or a subclass)
or the add-on's own :class:`RetargetError` (a rig that cannot be mapped or keyed), with a
message that says what to do; :func:`is_user_error` tells those from bugs, and the
operators report them and cancel.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys

#: The core modules the add-on uses: short name -> module path inside ``core``.
CORE_MODULES: dict[str, str] = {
    "errors": "errors",                  # NiftyError, InputError, MeshError
    "skeleton": "skeleton",              # the template skeleton, forward kinematics, FOOT_JOINTS
    "generate": "generate",              # GenerationRequest, generate_interaction_steps, check_mesh
    "mesh_file": "geometry.mesh_file",   # the caps on a target's size (check_mesh_size)
    "limits": "generate.limits",         # the sampling settings' ranges (check_settings)
    "finish": "generate.finish",         # Clean Up Feet: soles on the floor, planted feet held
    "hold": "generate.hold",             # standing feet held on the character's own bones
    "grasp": "generate.grasp",           # a lift's reaching wrists put on the object, on the character's bones
    "resample": "motion.resample",       # a Motion at the scene's frame rate
    "retime": "motion.retime",           # a Motion made to last the Duration (the approach stretched)
    "body": "body",                      # the default character's skinned body
    "library": "objects.library",        # the library chairs, boxes, ...
    "front": "objects.front",            # the front Auto finds (the panel's arrow)
    "motion_bvh": "io.motion_bvh",       # the one BVH writer (also the CLI's)
    "threads": "threads",                # torch's thread policy (the Threads preference's 0)
}


class RetargetError(Exception):
    """A rig cannot be mapped or keyed; the message says what to do (a user error, like
    core's NiftyError: the operators report it and cancel)."""


def core_root() -> str:
    """``<add-on>._nifty_core`` inside the built extension, else the top-level ``core``."""
    vendored = f"{__package__}._nifty_core"
    if __package__ and importlib.util.find_spec(vendored) is not None:
        return vendored
    return "core"


def core(name: str):
    """Import the core module known as ``name`` in :data:`CORE_MODULES`."""
    try:
        path = CORE_MODULES[name]
    except KeyError:
        raise KeyError(f"core module {name!r} is not in core_access.CORE_MODULES ({', '.join(CORE_MODULES)})") \
            from None
    if not _PREPARED:
        # before core's first import loads torch: OpenMP's idle threads sleep instead of
        # spinning (core.threads: spinning threads collapse when Blender or another
        # process uses the cores)
        importlib.import_module(f"{core_root()}.threads").prefer_passive_waiting()
        _PREPARED.append(True)
    return importlib.import_module(f"{core_root()}.{path}")


_PREPARED: list = []


def errors():
    return core("errors")


def NiftyError():  # noqa: N802 - reads like the class
    return errors().NiftyError


def input_error(message: str):
    return errors().InputError(message)


def mesh_error(message: str):
    return errors().MeshError(message)


def is_user_error(exc: BaseException) -> bool:
    """True for errors the user can act on (core's NiftyError, RetargetError): the
    operators report these and cancel; anything else is a bug and propagates."""
    if isinstance(exc, RetargetError):
        return True
    mod = sys.modules.get(f"{core_root()}.{CORE_MODULES['errors']}")
    return mod is not None and isinstance(exc, mod.NiftyError)
