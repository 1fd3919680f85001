"""Parametric objects to fit under anchor poses: chairs, stools, benches and boxes; since
issue 16 also bar stools with a footrest, tables, armchairs, sofas, yoga balls
(``ball``: a sphere) and suitcases with a handle.

Every object is a union of closed boxes (a ball: one sphere) in its canonical frame (DESIGN.md: origin at the
bottom centre of the bounding box, Z up, +Y out of the front). ``ObjectSpec`` is plain
data (kind + named parameters, metres), so an anchor file can carry it and anyone can
rebuild the same mesh. When the shared object library (``core.objects``) offers a mesh
for a kind it can be used through ``ObjectSpec(kind="mesh", ...)`` with a mesh file.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.errors import InputError

KINDS = ("chair", "stool", "bench", "box", "mesh", "bar_stool", "table", "armchair", "sofa", "ball", "suitcase",
         "raised_box")
#: kinds a person sits on; every one has a ``seat_height`` parameter (the top it is sat on)
SEAT_KINDS = ("chair", "stool", "bench", "bar_stool", "table", "armchair", "sofa", "ball")

_BOX_FACES = np.array([
    [0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
    [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7],
], dtype=np.int64)


def box_mesh(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned closed box, faces wound outwards."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[lo[0], lo[1], lo[2]], [hi[0], lo[1], lo[2]], [hi[0], hi[1], lo[2]], [lo[0], hi[1], lo[2]],
                  [lo[0], lo[1], hi[2]], [hi[0], lo[1], hi[2]], [hi[0], hi[1], hi[2]], [lo[0], hi[1], hi[2]]])
    return v, _BOX_FACES.copy()


def union_of_boxes(boxes) -> tuple[np.ndarray, np.ndarray]:
    verts, faces = [], []
    for lo, hi in boxes:
        v, f = box_mesh(lo, hi)
        faces.append(f + sum(len(x) for x in verts))
        verts.append(v)
    return np.concatenate(verts), np.concatenate(faces)


@dataclass(frozen=True)
class ObjectSpec:
    """``kind`` and its parameters (metres):

    chair/stool/bench: seat_height (top of the seat), seat_width (x), seat_depth (y),
        seat_thickness, leg (leg square size), back_height (above the seat, 0: none),
        back_thickness.
    box: width (x), depth (y), height (z).
    bar_stool: seat_height, seat_width, seat_depth, seat_thickness, leg, footrest_height
        (top of the rungs), rung (rung square size), back_height (0: none), back_thickness.
    table: seat_height (the top's upper face), seat_width (x), seat_depth (y),
        seat_thickness (the top), leg, apron (height of the aprons under the top).
    armchair / sofa: seat_height (top of the cushion), seat_width (between the arms),
        seat_depth (cushion, front to the backrest), seat_thickness (cushion), arm_width,
        arm_height (above the floor), back_height (above the seat), back_thickness, foot,
        base_recess (how far the base under the cushion stands back from its front).
    ball: seat_height (= the diameter: the top of the sphere, which rests on the floor).
    suitcase: width, depth, height (the body, on the floor), handle_length,
        handle_height (the bar's centre over the body's top), handle_radius.
    raised_box: width, depth, height (the box), elevation (its bottom over the floor: it
        stands on a table), support_width, support_depth (the table's top), support_front
        (how far the table's front edge is in front of the box's front face),
        support_thickness. Its frame is the floor under the box's bottom centre (the
        generation's canonical frame for an object off the floor, ``core.generate.scene``),
        so the floor stays z = 0 for the rollouts. ``boxes()`` is the box alone (what is
        lifted: its mesh, point cloud and metrics); ``support_boxes()`` the table, which
        the adapted anchors and the rollouts' collision prune (``rollout_spec``) also keep
        clear of.
    mesh: path (a mesh file; loaded by the caller).
    """

    kind: str
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InputError(f"object kind must be one of {KINDS}, got {self.kind!r}")

    def spheres(self) -> list[tuple[np.ndarray, float]]:
        """(centre (3,), radius) of the object's spheres (a ball); [] for the others."""
        if self.kind == "ball":
            r = self.params["seat_height"] / 2
            return [(np.array([0.0, 0.0, r]), float(r))]
        return []

    def boxes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        p = self.params
        if self.kind == "ball":
            return []
        if self.kind in ("bar_stool", "table", "armchair", "sofa", "suitcase"):
            from core.factory.anchors.kinds import kind_boxes

            return kind_boxes(self.kind, p)
        if self.kind == "box":
            w, d, h = p["width"], p["depth"], p["height"]
            return [(np.array([-w / 2, -d / 2, 0.0]), np.array([w / 2, d / 2, h]))]
        if self.kind == "raised_box":
            w, d, h, e = p["width"], p["depth"], p["height"], p["elevation"]
            box = [(np.array([-w / 2, -d / 2, e]), np.array([w / 2, d / 2, e + h]))]
            return box + (self.support_boxes() if p.get("with_support") else [])
        if self.kind in ("chair", "stool", "bench"):
            h, w, d = p["seat_height"], p["seat_width"], p["seat_depth"]
            t, leg = p.get("seat_thickness", 0.04), p.get("leg", 0.04)
            back_h, back_t = p.get("back_height", 0.0), p.get("back_thickness", 0.03)
            total_d = d + (back_t if back_h > 0 else 0.0)
            y0 = -total_d / 2                      # back of the object
            seat_y0 = y0 + (back_t if back_h > 0 else 0.0)
            boxes = [(np.array([-w / 2, seat_y0, h - t]), np.array([w / 2, seat_y0 + d, h]))]
            for sx in (-1, 1):
                for y_lo in (seat_y0, seat_y0 + d - leg):
                    x_lo = -w / 2 if sx < 0 else w / 2 - leg
                    boxes.append((np.array([x_lo, y_lo, 0.0]), np.array([x_lo + leg, y_lo + leg, h - t])))
            if back_h > 0:
                boxes.append((np.array([-w / 2, y0, h - t]), np.array([w / 2, y0 + back_t, h + back_h])))
            return boxes
        raise InputError(f"an object of kind {self.kind!r} has no parametric boxes")

    def support_boxes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The table a raised box stands on (its top and four legs); [] for the others."""
        if self.kind != "raised_box":
            return []
        p = self.params
        e, t, leg = p["elevation"], p.get("support_thickness", 0.03), 0.045
        sw, sd = p["support_width"], p["support_depth"]
        y1 = p["depth"] / 2 + p["support_front"]          # the table's front edge
        y0 = y1 - sd
        boxes = [(np.array([-sw / 2, y0, e - t]), np.array([sw / 2, y1, e]))]
        for x in (-sw / 2 + 0.04, sw / 2 - 0.04 - leg):
            for y in (y0 + 0.04, y1 - 0.04 - leg):
                boxes.append((np.array([x, y, 0.0]), np.array([x + leg, y + leg, e - t])))
        return boxes

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """(V, 3) vertices, (F, 3) faces in the object's canonical frame."""
        if self.kind == "mesh":
            import trimesh

            m = trimesh.load(self.params["path"], force="mesh")
            return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
        if self.kind == "ball":
            import trimesh

            (c, r), = self.spheres()
            m = trimesh.creation.icosphere(subdivisions=3, radius=r)
            return np.asarray(m.vertices, float) + c, np.asarray(m.faces, np.int64)
        return union_of_boxes(self.boxes())

    def box_signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Exact-outside signed distance (positive outside) to the union of boxes (and
        spheres: a ball)."""
        pts = np.asarray(points, float)
        best = np.full(pts.shape[:-1], np.inf)
        for c, r in self.spheres():
            best = np.minimum(best, np.linalg.norm(pts - c, axis=-1) - r)
        for lo, hi in self.boxes():
            c, e = (lo + hi) / 2, (hi - lo) / 2
            q = np.abs(pts - c) - e
            d = np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)
            best = np.minimum(best, d)
        return best

    def rollout_spec(self) -> "ObjectSpec":
        """The object as the rollouts' collision prune sees it: a bar stool without its
        rungs (the feet come off the footrest through where the rung is in the backwards
        motion the clips give; issue 16: without this no bar-stool tree survives its
        landing node); a raised box with the table under it. The mesh, point cloud and
        metrics keep the object's own parts."""
        if self.kind == "bar_stool":
            return ObjectSpec(self.kind, dict(self.params, footrest_height=0.0))
        if self.kind == "raised_box":
            # the rollouts keep out of the table under the box too
            return ObjectSpec(self.kind, dict(self.params, with_support=1.0))
        return self

    def to_json(self) -> dict:
        return {"kind": self.kind, "params": {k: (float(v) if not isinstance(v, str) else v) for k, v in self.params.items()}}

    @classmethod
    def from_json(cls, data: dict) -> "ObjectSpec":
        return cls(str(data["kind"]), dict(data.get("params", {})))

    @property
    def top_height(self) -> float:
        v, _ = self.mesh()
        return float(v[:, 2].max())
