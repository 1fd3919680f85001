"""Body-object proximity for one pose: distance to the object (D2O) and contact sets.

Both are exact against the object mesh; cheap bounds decide which body vertices need an
exact query (the bounding box gives a lower bound, the dense surface samples an upper
bound), so a body far from the object costs a k-d tree lookup.
"""

from __future__ import annotations

import numpy as np

from core.factory.metrics.object_geometry import ObjectGeometry


def distance_to_object(body_vertices: np.ndarray, obj: ObjectGeometry) -> float:
    """D2O: the smallest distance from the body surface (its vertices) to the object
    surface, 0 when a vertex is inside the object. body_vertices: (V, 3)."""
    v = np.asarray(body_vertices, dtype=np.float64)
    upper = float(obj.sample_distance(v).min())
    candidates = v[obj.box_distance(v) <= upper]
    if len(candidates) == 0:  # cannot happen (the nearest sample's vertex qualifies); be safe
        return upper
    signed = np.asarray(obj.query.signed_distance(candidates))
    return float(max(signed.min(), 0.0))


def contact_vertices(body_vertices: np.ndarray, obj: ObjectGeometry, tolerance: float = 0.0) -> np.ndarray:
    """Indices of the body vertices in contact: inside the object, or within ``tolerance``
    metres of its surface. body_vertices: (V, 3) -> sorted int64 indices."""
    v = np.asarray(body_vertices, dtype=np.float64)
    near = np.flatnonzero(obj.box_distance(v) <= tolerance)
    if len(near) == 0:
        return near.astype(np.int64)
    if tolerance <= 0.0:
        touching = np.asarray(obj.query.contains(v[near]), dtype=bool)
    else:
        touching = np.asarray(obj.query.signed_distance(v[near])) <= tolerance
    return near[touching].astype(np.int64)


def contact_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two sets of vertex indices; NaN when both are empty
    (neither pose touches the object: nothing to compare)."""
    a, b = np.unique(a), np.unique(b)
    union = np.union1d(a, b).size
    if union == 0:
        return float("nan")
    return float(np.intersect1d(a, b).size / union)
