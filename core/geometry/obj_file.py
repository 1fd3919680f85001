"""A small Wavefront OBJ reader: the vertices and the triangles, nothing else.

Why not trimesh, which reads every other format: importing trimesh takes 0.25 s (it
pulls networkx and more), a tenth of ``python -m core sample``'s whole run on this
machine (issue 18), for what is, in an OBJ, a list of ``v`` and ``f`` lines. Files this
reader does not take (a ``v`` line that is not three numbers, a face index that is not
an integer, an OBJ over :data:`FAST_OBJ_BYTES`) go to trimesh as before.

What it reads: ``v x y z [w | r g b]`` (the first three numbers), ``f`` with ``i``,
``i/t``, ``i//n`` or ``i/t/n`` corners, 1-based or negative (relative) indices, polygons
cut into a fan of triangles from their first corner. Everything else (``vt``, ``vn``,
``o``, ``g``, ``usemtl``, ``mtllib``, ``s``, ``l``, comments) is skipped. The vertices stay
in the file's order (trimesh can re-order them where texture coordinates split a vertex).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

#: Larger OBJ files go to trimesh: measured, this reader takes 0.1 s a MB, trimesh's
#: (vectorised) 0.05 s a MB after its 0.25 s import: they break even near 5 MB.
FAST_OBJ_BYTES = 4 << 20


class NotPlainObj(ValueError):
    """The file is not the plain OBJ this reader takes (the caller falls back)."""


def _index(token: bytes, count: int) -> int:
    i = int(token.split(b"/", 1)[0])
    if i < 0:
        return count + i
    if i == 0:
        raise NotPlainObj("an OBJ face index 0")
    return i - 1


def read_obj(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float64, faces (T, 3) int64) of an OBJ file; NotPlainObj where
    it is not one this reader takes. Indices are not range-checked here (the caller does)."""
    vertices: list[tuple[float, float, float]] = []
    triangles: list[tuple[int, int, int]] = []
    with open(Path(path), "rb") as handle:
        for line in handle:
            words = line.split()
            if not words:
                continue
            tag = words[0]
            try:
                if tag == b"v":
                    vertices.append((float(words[1]), float(words[2]), float(words[3])))
                elif tag == b"f":
                    n = len(vertices)
                    corners = [_index(w, n) for w in words[1:]]
                    if len(corners) < 3:
                        raise NotPlainObj("an OBJ face with fewer than three corners")
                    first = corners[0]
                    triangles.extend((first, corners[c], corners[c + 1]) for c in range(1, len(corners) - 1))
            except (ValueError, IndexError) as exc:
                raise NotPlainObj(str(exc)) from exc
    return (np.array(vertices, dtype=np.float64).reshape(-1, 3),
            np.array(triangles, dtype=np.int64).reshape(-1, 3))
