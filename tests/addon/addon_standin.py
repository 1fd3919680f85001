"""The add-on tests' STAND-IN generator: a captured CMU clip, moved so that it ends on
the object (tests of keying and retargeting need a realistic motion that ends at the
object, not the model; it needs no trained weights and is deterministic and fast).

It is injected through the job runner's documented hook, the generator of new jobs
(see nifty_blender/job.py): :func:`install` puts it on the registered runtime state
(``nifty_blender.runtime.state().generator``), which Generate, the preview and batch
use; ``nifty_blender.batch.main(argv, generator=standin_steps)`` for a batch run.
The product never chooses it: without the hook every job runs core's sampler.

Needs the shared CMU mocap (../shared/mocap/cmu, or NIFTY_MOCAP_DIR).
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass

import numpy as np

from core import skeleton as sk
from core.generate import MAX_START_DISTANCE_M
from core.errors import InputError
from core.factory.mocap import cmu
from core.factory.mocap.cached_set import default_mocap_dir
from core.motion import canonical
from core.motion import motion as motion_mod

_STANDIN_CLIPS = {"sit": ("sit/13_01.bvh", "sit/14_27.bvh", "sit/13_02.bvh"),
                  "lift": ()}


@dataclass
class StandInResult:
    motions: tuple
    scores: np.ndarray
    best: int
    fronts: tuple


@dataclass(frozen=True)
class _Step:
    index: int
    total: int


@functools.lru_cache(maxsize=8)
def load_clip(path: str):
    """A CMU clip of the shared mocap (``sit/13_01.bvh``) as a core Motion, cached."""
    folder = default_mocap_dir()
    if folder is None:
        raise InputError("the mocap stand-in needs ../shared/mocap/cmu (or NIFTY_MOCAP_DIR)")
    name = os.path.basename(path)[:-4]
    info = cmu.ClipInfo(path, name, name.split("_")[0], path.split("/")[0], "")
    return cmu.load_cmu_clip(folder, info).motion


def _lift_clips() -> tuple[str, ...]:
    folder = default_mocap_dir()
    if folder is None:
        return ()
    return tuple(sorted(f"lift/{n}" for n in os.listdir(os.path.join(folder, "lift")) if n.endswith(".bvh")))[:3]


def _seat_estimate(vertices, faces):
    """Height and xy centre of the largest upward-facing surface 0.2-1.0 m up."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(n, axis=1) / 2
    nz = n[:, 2] / np.maximum(2 * area, 1e-12)
    centre = tri.mean(1)
    up = (nz > 0.9) & (centre[:, 2] > 0.15) & (centre[:, 2] < 1.0)
    if not up.any():
        up = nz > 0.9
    if not up.any():
        return float(vertices[:, 2].max()), vertices[:, :2].mean(0)
    bins = np.round(centre[up, 2] / 0.02)
    best = max(set(bins.tolist()), key=lambda b: area[up][bins == b].sum())
    sel = np.where(up)[0][bins == best]
    w = area[sel]
    return float(np.average(centre[sel, 2], weights=w)), np.average(centre[sel, :2], axis=0, weights=w)


def standin_steps(i):
    """The stand-in generator: ``i`` is the job's Inputs; yields like the sampler,
    returns a result like it (see the module docstring)."""
    skeleton = sk.Skeleton.from_bone_lengths(i.bone_lengths)
    paths = _STANDIN_CLIPS["sit"] if i.action == "sit" else _lift_clips()
    if not paths:
        raise InputError("no stand-in clips for this action")
    total = max(1, i.steps or 3)  # None: the weights' own plan (3 steps for the shipped ones)
    rng = np.random.default_rng(i.seed)
    order = rng.permutation(len(paths))
    seat_z, seat_xy = _seat_estimate(i.vertices, i.faces)
    lo, hi = i.vertices.min(0), i.vertices.max(0)
    centre = (lo[:2] + hi[:2]) / 2
    to_start = np.asarray(i.start_xy) - centre
    if np.linalg.norm(to_start) > MAX_START_DISTANCE_M:
        raise InputError(f"the character starts {np.linalg.norm(to_start):.1f} m from the object; "
                          "move it within 5 m")
    if i.front != "auto":
        front = np.array({"+x": (1, 0), "-x": (-1, 0), "+y": (0, 1), "-y": (0, -1)}[i.front], dtype=float)
    else:
        front = to_start / max(np.linalg.norm(to_start), 1e-9)
    motions = []
    for k in range(i.num_samples):
        clip = load_clip(paths[order[k % len(paths)]])
        joints = clip.joints()
        if i.action == "sit":
            # settled: the lowest pelvis among the first two thirds of the clip
            end = int(np.argmin(joints[: max(2, 2 * len(joints) // 3), 0, 2]))
        else:
            wrists = joints[:, [20, 21], 2].mean(1)
            end = int(np.argmin(wrists[: max(2, 2 * len(joints) // 3)]))
        n = int(round(i.duration_s * 30)) + 1
        begin = max(0, end + 1 - n)
        m = clip.slice(begin, end + 1)
        scale = skeleton.pelvis_height() / clip.skeleton.pelvis_height()
        m = motion_mod.Motion(m.rotations, m.root_translation * scale, skeleton, 30.0)
        j = m.joints()
        last_facing = canonical.facing_direction(j[-1])
        want = front if i.action == "sit" else -front
        yaw = math.atan2(want[1], want[0]) - math.atan2(last_facing[1], last_facing[0])
        moved = canonical.FloorTransform(yaw, (0.0, 0.0)).apply_motion(m)
        j = moved.joints()
        if i.action == "sit":
            goal_xy = seat_xy
        else:
            goal_xy = centre + front * (0.25 + 0.5 * float(np.abs(hi[:2] - lo[:2]).max()))
        trans = moved.root_translation.copy()
        trans[:, :2] += goal_xy - trans[-1, :2]
        trans[:, 2] -= j[0][list(sk.FOOT_JOINTS), 2].min()  # feet on the floor at the start
        if i.action == "sit":
            # pelvis 9 cm above the seat at the end, blended in over the last second
            dz = seat_z + 0.09 - trans[-1, 2]
            ramp = np.clip((np.arange(len(trans)) - (len(trans) - 30)) / 30.0, 0.0, 1.0)
            trans[:, 2] += dz * ramp
        motions.append(motion_mod.Motion(moved.rotations, trans, skeleton, 30.0))
    for s in range(total):
        yield _Step(s + 1, total)
    return StandInResult(tuple(motions), np.arange(len(motions), dtype=np.float64), 0,
                         tuple([i.front] * len(motions)))


standin_steps.generator_name = "mocap-standin"


def install() -> None:
    """Make the registered add-on's new jobs use the stand-in (call after register())."""
    from nifty_blender import runtime

    runtime.state().generator = standin_steps
