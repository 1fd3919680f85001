"""Which way an object faces, read from its geometry: the side a person sits down from
or approaches to lift it (+Y of the object canonical frame).

1. The footprint's orientation: the minimum-area rectangle around the object's points
   seen from above (rotating calipers over the convex hull). Furniture is rectangular or
   round; its sides are the four candidate fronts, whatever the object's turn in the
   world.
2. A back: the seat is the largest upward-facing surface 0.15-1.0 m up. Surface above
   the seat by more than ``BACK_CLEARANCE_M`` (a backrest, arms) lies behind and beside
   the sitter: the front is the candidate that points most directly away from that
   surface's centre of area. Arms alone cancel left and right, so only what leans to
   one side decides; below ``BACK_MIN_OFFSET_M`` the object has no back.
   (A chair is lifted from its front as well.)
3. Without a back (stools, benches, balls, tables, boxes, suitcases): the object faces
   the person. An elongated footprint (a bench, a table, a suitcase) is used from a long
   side, so only the two long sides are candidates; of the candidates, the one that
   points most towards the person's start wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.spatial

from core.errors import MeshError
from core.objects.point_cloud import sample_surface_points

SEAT_MIN_M, SEAT_MAX_M = 0.15, 1.0
BACK_CLEARANCE_M = 0.08     # surface this far above the seat top is a back or arms
BACK_MIN_OFFSET_M = 0.04    # the back's centre of area at least this far from the seat's centre
BACK_MIN_AREA_SHARE = 0.15  # ... and at least this share of the seat's area
ELONGATED = 1.4             # footprint length / width beyond which only the long sides face anyone
POINTS = 4000
#: kinds (the library's and the generalisation set's) whose front is their open side, away
#: from a back and arms
KINDS_WITH_BACK = frozenset({"chair", "armchair", "sofa", "tall_back_chair", "bar_stool_with_back",
                             "garden_bench_with_back", "deep_armchair"})
#: ... and those whose front is a long side where they are elongated (near-square ones,
#: like stools and yoga balls, face whoever comes: no side is wrong)
KINDS_WITH_FRONT = KINDS_WITH_BACK | {"bench", "table", "box", "suitcase", "wide_crate", "flat_parcel"}
FRONT_TOLERANCE_DEG = 10.0


@dataclass(frozen=True)
class FrontEstimate:
    """direction: (2,) unit world xy vector out of the object's front; rotation: (2, 2)
    whose columns are the footprint's axes (x, then y = direction); reason: "back" (a
    backrest decided), "long side" or "facing the person"."""

    direction: np.ndarray
    rotation: np.ndarray
    reason: str

    @property
    def from_geometry(self) -> bool:
        """True where the object itself decides (a back), not the person's position."""
        return self.reason == "back"

    def yaw_deg(self) -> float:
        """The front as degrees about +Z from world +Y (0 = +Y, 90 = -X)."""
        return math.degrees(math.atan2(-self.direction[0], self.direction[1]))


def footprint_axes(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) points -> (2,) unit axis of the minimum-area enclosing rectangle and its
    (2,) extents along (axis, axis turned +90 degrees)."""
    hull = xy[scipy.spatial.ConvexHull(xy).vertices] if len(xy) >= 3 else xy
    best = None
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        edge = b - a
        length = float(np.hypot(*edge))
        if length < 1e-9:
            continue
        u = edge / length
        v = np.array([-u[1], u[0]])
        extent = np.array([np.ptp(hull @ u), np.ptp(hull @ v)])
        area = float(extent.prod())
        if best is None or area < best[0] - 1e-12:
            best = (area, u, extent)
    if best is None:
        return np.array([1.0, 0.0]), np.zeros(2)
    return best[1], best[2]


def _seat(normals_up: np.ndarray, areas: np.ndarray, centres: np.ndarray):
    """Height and (2,) xy centre of the largest upward-facing surface SEAT_MIN-SEAT_MAX up."""
    up = normals_up & (centres[:, 2] > SEAT_MIN_M) & (centres[:, 2] < SEAT_MAX_M)
    if not up.any():
        return None
    bins = np.round(centres[up, 2] / 0.02)
    weights = areas[up]
    best = max(set(bins.tolist()), key=lambda b: weights[bins == b].sum())
    sel = bins == best
    height = float(np.average(centres[up][sel, 2], weights=weights[sel]))
    return height, np.average(centres[up][sel, :2], axis=0, weights=weights[sel]), float(weights[sel].sum())


def estimate_front(vertices: np.ndarray, faces: np.ndarray, toward_xy: np.ndarray | None = None) -> FrontEstimate:
    """The object's front in the world (see the module docstring). ``toward_xy``: where
    the person starts (world xy); without it, an object with no back faces world -Y.

    vertices (V, 3) world metres, Z up; faces (T, 3)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        raise MeshError("the object has no faces")
    points = sample_surface_points(v, f, POINTS, seed=0).astype(np.float64)
    axis, extent = footprint_axes(points[:, :2])
    perpendicular = np.array([-axis[1], axis[0]])
    centre = (points[:, :2].min(0) + points[:, :2].max(0)) / 2
    # the footprint's sides: +-axis, +-perpendicular; the long sides face along the short extent
    long_axis, short_axis = (axis, perpendicular) if extent[0] >= extent[1] else (perpendicular, axis)
    elongated = min(extent) > 0 and max(extent) / min(extent) > ELONGATED
    candidates = [short_axis, -short_axis] if elongated else [axis, -axis, perpendicular, -perpendicular]

    tri = v[f]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    areas = np.linalg.norm(cross, axis=1) / 2
    up = cross[:, 2] / np.maximum(2 * areas, 1e-12) > 0.9
    seat = _seat(up, areas, tri.mean(1))
    if seat is not None:
        height, seat_xy, seat_area = seat
        above = points[:, 2] > height + BACK_CLEARANCE_M
        share = above.mean() * areas.sum() / max(seat_area, 1e-9)
        if above.any() and share >= BACK_MIN_AREA_SHARE:
            back = points[above, :2].mean(0) - seat_xy
            if np.hypot(*back) >= BACK_MIN_OFFSET_M:
                away = -back / np.hypot(*back)
                # a back decides among all four sides (a sofa faces a long side, a deep armchair a short one)
                four = [axis, -axis, perpendicular, -perpendicular]
                return _estimate(max(four, key=lambda c: float(c @ away)), "back")
    to_person = np.array([0.0, -1.0]) if toward_xy is None else np.asarray(toward_xy, np.float64) - centre
    if np.hypot(*to_person) < 1e-9:
        to_person = np.array([0.0, -1.0])
    best = max(candidates, key=lambda c: float(c @ to_person))
    return _estimate(best, "long side" if elongated else "facing the person")


def _estimate(direction: np.ndarray, reason: str) -> FrontEstimate:
    y = np.asarray(direction, dtype=np.float64) / np.hypot(*direction)
    x = np.array([y[1], -y[0]])  # x = y x z: right-handed with Z up
    return FrontEstimate(y, np.stack([x, y], axis=1), reason)


def object_frame_from_front(vertices: np.ndarray, front: FrontEstimate) -> np.ndarray:
    """(4, 4) object canonical -> world: +Y along the front, origin at the bottom centre
    of the bounding box in that turned frame."""
    v = np.asarray(vertices, dtype=np.float64)
    rot = np.eye(3)
    rot[:2, :2] = front.rotation
    local = v @ rot  # world -> turned frame (rotation only)
    lo, hi = local.min(0), local.max(0)
    origin_local = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = rot @ origin_local
    return m


def front_is_right(kind: str, vertices: np.ndarray, direction: np.ndarray) -> bool | None:
    """Whether a chosen front ``direction`` (2,) is the true front of an object of ``kind``
    whose ``vertices`` (V, 3) lie in its canonical frame (front +y), within
    ``FRONT_TOLERANCE_DEG``: for a kind with a back, +y; for an elongated one (footprint
    x over ``ELONGATED`` times y), either long side; None where there is no front to score
    (a stool, a near-square box or table)."""
    if kind not in KINDS_WITH_FRONT:
        return None
    d = np.asarray(direction, dtype=np.float64)[:2]
    d = d / max(float(np.linalg.norm(d)), 1e-12)
    cos = math.cos(math.radians(FRONT_TOLERANCE_DEG))
    if kind in KINDS_WITH_BACK:
        return bool(d[1] > cos)
    size = np.ptp(np.asarray(vertices, dtype=np.float64)[:, :2], axis=0)
    if size[0] > ELONGATED * size[1]:
        return bool(abs(d[1]) > cos)
    return None
