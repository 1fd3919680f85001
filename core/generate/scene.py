"""A request -> the sampler's conditions: the object's frame(s), its points, the person's
frame, skeleton and start pose."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from core.diffusion.conditions import Conditions
from core.errors import InputError, MeshError
from core.generate.limits import check_request
from core.generate.models import InteractionModels
from core.generate.request import FRONTS, MAX_OBJECT_M, MAX_START_DISTANCE_M, MIN_OBJECT_M, GenerationRequest
from core.geometry.mesh_file import check_mesh_size
from core.motion.canonical import FloorTransform
from core.motion.pose_state import STATE_SIZE
from core.objects.front import estimate_front, object_frame_from_front
from core.objects.point_cloud import MODEL_POINT_COUNT, sample_surface_points
from core.skeleton import Skeleton

GIVEN_FRONT = "given"  # the front name of a request's explicit object_frame
#: An object's lowest point may lie this far above or below the floor (z = 0), metres.
FLOOR_TOLERANCE_M = 0.02
#: An object to lift may instead stand on a table, counter or shelf whose top is this
#: high (metres): the raised lift anchors' tables are 0.40-0.95 m (issue 16).
RAISED_M = (0.35, 1.0)


@dataclass(frozen=True)
class PreparedScene:
    conditions: Conditions            # batch num_samples
    world_from_person: FloorTransform
    fronts: tuple[str, ...]
    skeleton: Skeleton
    world_from_objects: tuple[np.ndarray, ...]   # per candidate: (4, 4) object canonical -> world


def object_frame_matrix(vertices: np.ndarray, front: str) -> np.ndarray:
    """(4, 4) object canonical -> world for a front direction (see ``request.py``)."""
    fx, fy = FRONTS[front]
    y = np.array([fx, fy, 0.0])
    x = np.cross(y, [0.0, 0.0, 1.0])
    rot = np.stack([x, y, [0.0, 0.0, 1.0]], axis=1)
    lo, hi = vertices.min(0), vertices.max(0)
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]
    return m


def front_name(direction: np.ndarray) -> str:
    """A world direction's name: "+x", "-x", "+y", "-y" for the axes, else "yaw N deg"
    (degrees about +Z from world +Y, 90 = -X)."""
    for name, axis in FRONTS.items():
        if float(np.dot(direction, axis)) > 1 - 1e-9:
            return name
    return f"yaw {math.degrees(math.atan2(-direction[0], direction[1])):.0f} deg"


def is_raised(vertices: np.ndarray) -> bool:
    """Whether an object stands off the floor (on a table or shelf): its lowest point
    more than :data:`FLOOR_TOLERANCE_M` over z = 0; False for vertices that are not a
    finite (V, 3) array (``check_mesh`` says what is wrong with them)."""
    v = np.asarray(vertices)
    if v.ndim != 2 or v.shape[1:] != (3,) or not len(v) or not np.isfinite(v).all():
        return False
    return float(v[:, 2].min()) > FLOOR_TOLERANCE_M


def check_mesh(vertices: np.ndarray, faces: np.ndarray, action: str | None = None) -> None:
    """MeshError, saying what to do, for a mesh the models cannot take: no triangles, NaN,
    bad indices, over the caps (``core.geometry.mesh_file``), far too big or small (a unit
    mistake), or not standing on the floor (its lowest point more than
    :data:`FLOOR_TOLERANCE_M` above or below z = 0: the models learned objects on the floor;
    a chair modelled 50 cm up by mistake is refused with the height found, not moved, so
    that what is keyed matches the scene). With ``action="lift"`` an object may instead
    stand on a surface :data:`RAISED_M` high (a box on a table)."""
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) < 3 or faces.ndim != 2 or faces.shape[1] != 3 or not len(faces):
        raise MeshError("the object needs at least one triangle: vertices (V, 3) and faces (T, 3)")
    check_mesh_size(len(vertices), len(faces))
    if not np.isfinite(vertices).all():
        raise MeshError("the object's vertices contain NaN or inf")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError("the object's faces index vertices that do not exist")
    size = float((vertices.max(0) - vertices.min(0)).max())
    if size > MAX_OBJECT_M:
        raise MeshError(
            f"the object is {size:.1f} m across: far bigger than a chair or a box ({MIN_OBJECT_M}-{MAX_OBJECT_M} m). "
            "Is it in centimetres or millimetres? Apply the scale (e.g. x0.01) so it is in metres."
        )
    if size < MIN_OBJECT_M:
        raise MeshError(
            f"the object is only {size * 100:.1f} cm across: far smaller than a chair or a box "
            f"({MIN_OBJECT_M}-{MAX_OBJECT_M} m). Is its scale wrong (e.g. in kilometres, or scaled down)?"
        )
    bottom = float(vertices[:, 2].min())
    if action == "lift" and RAISED_M[0] <= bottom <= RAISED_M[1]:
        return
    if abs(bottom) > FLOOR_TOLERANCE_M:
        where = "above" if bottom > 0 else "below"
        raised = (f" or onto a table or shelf {RAISED_M[0] * 100:.0f}-{RAISED_M[1] * 100:.0f} cm up (its lowest point "
                  f"there) to lift it from one" if action == "lift" else
                  " (an object on a table or shelf can be lifted, not sat on)")
        raise MeshError(
            f"the object's lowest point is {abs(bottom) * 100:.0f} cm {where} the floor (z = {bottom:.3f} m): NIFTY "
            f"animates objects that stand on the floor (z = 0, within {FLOOR_TOLERANCE_M * 100:.0f} cm). Move it "
            f"{'down' if bottom > 0 else 'up'} by {abs(bottom):.3f} m so it stands on the floor"
            + (raised if bottom > 0 else "")
        )


def _on_floor(frame: np.ndarray) -> np.ndarray:
    m = np.array(frame, dtype=np.float64)
    m[2, 3] = 0.0
    return m


def _check_object_frame(frame: np.ndarray) -> np.ndarray:
    m = np.asarray(frame, dtype=np.float64)
    upright = m.shape == (4, 4) and np.isfinite(m).all() and np.allclose(m[3], [0, 0, 0, 1]) \
        and np.allclose(m[:3, 2], [0, 0, 1], atol=1e-6) and np.allclose(m[:3, :3].T @ m[:3, :3], np.eye(3), atol=1e-6)
    if not upright:
        raise InputError("object_frame must be a (4, 4) rigid transform that keeps Z up")
    return m


def _skeleton(request: GenerationRequest) -> Skeleton:
    if request.skeleton_offsets is not None:
        if request.bone_lengths is not None:
            raise InputError("give bone_lengths or skeleton_offsets, not both")
        offsets = np.asarray(request.skeleton_offsets, dtype=np.float64)
        if offsets.shape != (22, 3) or not np.isfinite(offsets).all():
            raise InputError("skeleton_offsets must be (22, 3) finite rest offsets in metres")
        return Skeleton(offsets.copy())
    if request.bone_lengths is None:
        return Skeleton.template()
    if len(request.bone_lengths) != 21 or not all(0 <= b < 2.0 for b in request.bone_lengths):
        raise InputError("bone_lengths must be 21 lengths in metres (one per bone to joints 1..21)")
    return Skeleton.from_bone_lengths(np.asarray(request.bone_lengths))


def prepare_scene(request: GenerationRequest, models: InteractionModels) -> PreparedScene:
    check_request(request)
    vertices = np.asarray(request.vertices, dtype=np.float64)
    faces = np.asarray(request.faces, dtype=np.int64)
    check_mesh(vertices, faces, request.action)
    if request.front != "auto" and request.front not in FRONTS:
        raise InputError(f"front must be 'auto' or one of {sorted(FRONTS)}, got {request.front!r}")
    if request.num_samples < 1:
        raise InputError("num_samples must be at least 1")
    lo, hi = vertices.min(0), vertices.max(0)
    centre = (lo[:2] + hi[:2]) / 2
    estimate = None
    if request.object_frame is None and request.front == "auto":
        # the front read from the geometry (a back decides; else the side facing the start)
        estimate = estimate_front(vertices, faces, None if request.start_xy is None else np.asarray(request.start_xy))
    if request.start_xy is None:
        if estimate is not None:
            away = estimate.direction
        elif request.object_frame is not None:
            away = np.asarray(request.object_frame, dtype=np.float64)[:2, 1]
        else:
            away = np.array(FRONTS[request.front])
        start = centre + away * (models.settings.start_distance + float(np.linalg.norm(hi[:2] - lo[:2])) / 2)
    else:
        start = np.asarray(request.start_xy, dtype=np.float64)
    distance = float(np.linalg.norm(start - centre))
    if distance > MAX_START_DISTANCE_M:
        raise InputError(
            f"the character starts {distance:.2f} m from the object; the models learned approaches of at most "
            f"{MAX_START_DISTANCE_M:.0f} m. Move the character closer."
        )
    if request.facing_deg is None:
        to_obj = centre - start
        yaw = math.atan2(-to_obj[0], to_obj[1]) if np.linalg.norm(to_obj) > 1e-6 else 0.0
    else:
        yaw = math.radians(request.facing_deg)
    world_from_person = FloorTransform(yaw, (float(start[0]), float(start[1])))
    person_from_world = world_from_person.inverse().matrix()
    skeleton = _skeleton(request)

    if request.object_frame is not None:
        frames = {GIVEN_FRONT: _check_object_frame(request.object_frame)}
    elif estimate is not None:
        frames = {front_name(estimate.direction): object_frame_from_front(vertices, estimate)}
    else:
        frames = {request.front: object_frame_matrix(vertices, request.front)}
    if is_raised(vertices):
        # an object on a table: its frame's origin is the floor under its bottom centre,
        # as the raised lift anchors' objects are (``core.factory.anchors.objects``), so
        # the models see how high it stands in its points
        frames = {name: _on_floor(m) for name, m in frames.items()}
    names = list(frames)
    # one surface sample (the costly part on a dense mesh: every triangle's area), seen
    # from the object's frame
    world_points = sample_surface_points(vertices, faces, MODEL_POINT_COUNT, seed=request.seed).astype(np.float64)
    per_front = {}
    for front, world_from_object in frames.items():
        points = ((world_points - world_from_object[:3, 3]) @ world_from_object[:3, :3]).astype(np.float32)
        per_front[front] = (torch.from_numpy(points), torch.from_numpy(person_from_world @ world_from_object).float())
    chosen = tuple(names[i % len(names)] for i in range(request.num_samples))
    n = request.num_samples
    if request.start_state is None:
        start_state = models.start_pose.state(skeleton)
    else:
        start_state = torch.as_tensor(np.asarray(request.start_state, dtype=np.float32))
        if start_state.shape != (STATE_SIZE,) or not torch.isfinite(start_state).all():
            raise InputError(f"start_state must be a ({STATE_SIZE},) finite pose state")
    conditions = Conditions(
        torch.stack([per_front[f][0] for f in chosen]),
        torch.stack([per_front[f][1] for f in chosen]),
        torch.tensor(skeleton.offsets, dtype=torch.float32).expand(n, 22, 3),
        start_state.expand(n, -1),
    )
    return PreparedScene(conditions, world_from_person, chosen, skeleton, tuple(frames[f] for f in chosen))
